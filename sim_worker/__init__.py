"""The MuJoCo sim worker: scene, slides, the visual-servo funnel and the `atg-worker` CLI.

Talks to the service over HTTP only; never opens the database, never imports `service`.
"""

import os

# Headless CPU rendering, and one BLAS thread per worker process: the servo's small matrix
# products ran far slower with OpenBLAS's idle threads spinning
# (docs/decisions/0006-one-blas-thread-and-one-renderer-per-process.md). Set before numpy or
# mujoco load; an explicit setting in the environment wins.
os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
