import os

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("RLHP_TORCH_THREADS", "1")
# One BLAS/OpenMP thread in the test process and the processes it starts, as `rlhp sweep` gives
# its cells (torch already has one: RLHP_TORCH_THREADS). The suite's processes share two cores,
# and a threaded OpenBLAS that waits on a busy core makes r̂'s small per-step matmuls (the fused
# numpy ensemble) some 20× slower. Set here, before anything imports numpy.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")
