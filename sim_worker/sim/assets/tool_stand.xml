<!--
  atg's tool-stand scene: a torso with an RGB-D head camera looking 53 degrees down at a table,
  a 7-joint right arm with a three-finger hand fixed in an open pregrasp shape, and a tool stand
  0.6 m in front of the robot; the object is spliced in from its spec at load (the comments
  mark where). World frame: X forward, Y left, Z up (metres).
  No geom collides (contype = conaffinity = 0): the experiment measures poses, not contacts, and
  a stationary stand must never be pushed by a servo step. Textures "<part>.png" are generated
  from seeds at load time (sim_worker/textures.py) and passed as MJCF assets.
-->
<mujoco model="atg_tool_stand">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002" integrator="implicitfast" gravity="0 0 -9.81"/>

  <visual>
    <quality shadowsize="0" offsamples="0"/>
    <global offwidth="1280" offheight="960"/>
    <headlight ambient="0.35 0.35 0.35" diffuse="0.45 0.45 0.45" specular="0 0 0"/>
    <map znear="0.05" zfar="20"/>
  </visual>

  <default>
    <geom contype="0" conaffinity="0" density="500"/>
    <joint damping="2.0" armature="0.05"/>
    <position inheritrange="1"/>
    <site rgba="1 0 0 0" size="0.004"/>
  </default>

  <asset>
    <texture name="palm" type="cube" file="palm.png"/>
    <texture name="thumb" type="cube" file="thumb.png"/>
    <texture name="index" type="cube" file="index.png"/>
    <texture name="middle" type="cube" file="middle.png"/>
    <texture name="forearm" type="cube" file="forearm.png"/>
    <texture name="stand" type="cube" file="stand.png"/>
    <material name="palm" texture="palm" specular="0.1"/>
    <material name="thumb" texture="thumb" specular="0.1"/>
    <material name="index" texture="index" specular="0.1"/>
    <material name="middle" texture="middle" specular="0.1"/>
    <material name="forearm" texture="forearm" specular="0.1"/>
    <material name="stand" texture="stand" specular="0.1"/>
    <material name="table" rgba="0.55 0.45 0.35 1" specular="0"/>
    <material name="robot" rgba="0.75 0.75 0.78 1" specular="0.2"/>
    <material name="floor" rgba="0.3 0.3 0.32 1" specular="0"/>
    <!-- object assets -->
  </asset>

  <worldbody>
    <light name="key" pos="0.6 -0.4 2.2" dir="0 0.2 -1" directional="true" diffuse="0.55 0.55 0.55"
           castshadow="false"/>
    <!-- A thin box, not a plane: MuJoCo draws planes as fine grids, which doubled the CPU
         rendering cost of a frame (8 ms -> 3.7 ms at 320x240 with the box). -->
    <geom name="floor" type="box" pos="0 0 -0.05" size="3 3 0.05" material="floor"/>

    <!-- The table: top surface at z = 0.70 m, front edge 0.30 m in front of the robot. -->
    <body name="table" pos="0.65 0 0.35">
      <geom name="table_top" type="box" size="0.35 0.6 0.35" material="table"/>
    </body>

    <!-- The robot's torso and head (static: only the arm moves). -->
    <body name="torso" pos="0 0 0">
      <geom name="pelvis" type="box" pos="0 0 0.55" size="0.12 0.16 0.08" material="robot"/>
      <geom name="chest" type="box" pos="0 0 0.95" size="0.11 0.18 0.2" material="robot"/>
      <geom name="neck" type="capsule" fromto="0.02 0 1.15 0.04 0 1.25" size="0.04" material="robot"/>
      <geom name="head" type="sphere" pos="0.1 0 1.33" size="0.1" material="robot"/>
      <!-- Head RGB-D camera at (0.2, 0, 1.35), optical axis 53 degrees below horizontal,
           turned 5 degrees to the right so the tool and the hand beside it share the view. -->
      <camera name="head" pos="0.2 0 1.35" xyaxes="-0.0872 -0.9962 0 0.7956 -0.0696 0.6018" fovy="30"/>

      <!-- Right arm. Zero configuration: the arm hangs straight down at the side (the park pose). -->
      <body name="shoulder" pos="0.1 -0.22 1.1" gravcomp="1">
        <joint name="shoulder_pitch" axis="0 -1 0" range="-1.0 2.6"/>
        <joint name="shoulder_roll" axis="1 0 0" range="-1.6 0.6"/>
        <joint name="shoulder_yaw" axis="0 0 1" range="-1.8 1.8"/>
        <geom name="shoulder_ball" type="sphere" size="0.05" material="robot"/>
        <geom name="upper_arm" type="capsule" fromto="0 0 0 0 0 -0.30" size="0.04" material="robot"/>
        <body name="forearm" pos="0 0 -0.30" gravcomp="1">
          <joint name="elbow" axis="0 -1 0" range="0.0 2.6"/>
          <geom name="forearm" type="capsule" fromto="0 0 0 0 0 -0.27" size="0.032" material="forearm"/>
          <body name="wrist" pos="0 0 -0.29" gravcomp="1">
            <joint name="wrist_yaw" axis="0 0 1" range="-2.0 2.0" damping="0.5" armature="0.02"/>
            <joint name="wrist_pitch" axis="0 1 0" range="-1.4 1.4" damping="0.5" armature="0.02"/>
            <joint name="wrist_roll" axis="1 0 0" range="-1.4 1.4" damping="0.5" armature="0.02"/>
            <geom name="wrist_ball" type="sphere" size="0.028" material="robot"/>
            <!-- Hand frame: x along the hand (away from the wrist), y the palm normal (the side the
                 fingers close towards), z = x cross y. -->
            <body name="hand" pos="0 0 -0.02" quat="0.70710678 0 0.70710678 0" gravcomp="1">
              <geom name="palm" type="box" pos="0.055 0 0" size="0.045 0.0125 0.042" material="palm"/>
              <body name="thumb" pos="0.022 0.0125 0" gravcomp="1">
                <geom name="thumb" type="capsule" fromto="0 0 0 0 0.058 0.004" size="0.0095" material="thumb"/>
              </body>
              <body name="index" pos="0.09 0.0125 0.02" gravcomp="1">
                <geom name="index" type="capsule" fromto="0 0 0 0 0.06 0" size="0.0095" material="index"/>
              </body>
              <body name="middle" pos="0.09 0.0125 -0.02" gravcomp="1">
                <geom name="middle" type="capsule" fromto="0 0 0 0 0.06 0" size="0.0095" material="middle"/>
              </body>
              <!-- Grasp centre: between thumb and fingers, where the handle sits at pregrasp. -->
              <site name="grasp" pos="0.056 0.045 0"/>
            </body>
          </body>
        </body>
      </body>
    </body>

    <!-- The tool stand on the table 0.6 m in front of the robot, carrying the scene's object (an
         object spec, sim_worker/sim/object_mjcf.py: on the post's top, or on the table when it
         rests there and the stand is left out). A mocap body, so the object's X-Y offset (the
         paper's second kind of noise) is a pose change, not physics. -->
    <body name="tool_stand" mocap="true" pos="0.6 0 0.70">
      <!-- stand -->
      <geom name="stand_base" type="box" pos="0 0 0.01" size="0.045 0.045 0.01" material="stand"/>
      <geom name="stand_post" type="box" pos="0 0 0.06" size="0.026 0.026 0.04" material="stand"/>
      <!-- /stand -->
      <!-- carried object -->
    </body>
    <!-- top-level objects -->
  </worldbody>

  <actuator>
    <position name="shoulder_pitch" joint="shoulder_pitch" kp="400" kv="40"/>
    <position name="shoulder_roll" joint="shoulder_roll" kp="400" kv="40"/>
    <position name="shoulder_yaw" joint="shoulder_yaw" kp="300" kv="25"/>
    <position name="elbow" joint="elbow" kp="300" kv="25"/>
    <position name="wrist_yaw" joint="wrist_yaw" kp="60" kv="4"/>
    <position name="wrist_pitch" joint="wrist_pitch" kp="60" kv="4"/>
    <position name="wrist_roll" joint="wrist_roll" kp="60" kv="4"/>
  </actuator>
</mujoco>
