import os

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("RLHP_TORCH_THREADS", "1")
