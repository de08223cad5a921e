"""The simulated world: the MuJoCo scene (scene.Scene, composed of its parts here), the robot's
body, inverse kinematics, the head camera, physics, ground truth and textures."""
