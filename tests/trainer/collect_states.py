"""odm collect's physics states (infos/qpos, infos/qvel) in a hopper collection, read with h5py.

  collect_states.py DIR    DIR holds odm collect's five levels of hopper

Every level has the states, float32, N x nq and N x nv with metadata/odm/infos/nq and nv; and
each row's state is the one its observation was made in: hopper observes qpos[1:] and qvel
clipped to [-10, 10], so the stored observation is those of the stored state exactly (the
C++ side, setting a copy to a stored state: tests/mujoco_snapshot_test.cpp). Exit 77 without h5py.
"""
import sys

try:
    import h5py
    import numpy as np
except ImportError:
    sys.exit(77)

folder = sys.argv[1]
for level in ["random", "medium", "medium-replay", "expert", "medium-expert"]:
    with h5py.File(f"{folder}/{level}.hdf5", "r") as f:
        obs, q, v = f["observations"][:], f["infos/qpos"][:], f["infos/qvel"][:]
        nq, nv = int(f["metadata/odm/infos/nq"][()]), int(f["metadata/odm/infos/nv"][()])
        if q.dtype != np.float32 or v.dtype != np.float32 or q.shape != (len(obs), nq) or v.shape != (len(obs), nv):
            print(f"{level}: qpos {q.dtype} {q.shape}, qvel {v.dtype} {v.shape}, {len(obs)} rows, nq {nq}, nv {nv}")
            sys.exit(1)
        if not np.array_equal(obs[:, :nq - 1], q[:, 1:]) or not np.array_equal(obs[:, nq - 1:], np.clip(v, -10, 10)):
            bad = np.flatnonzero((obs[:, :nq - 1] != q[:, 1:]).any(1) | (obs[:, nq - 1:] != np.clip(v, -10, 10)).any(1))
            print(f"{level}: {len(bad)} rows whose observation is not their state's, the first {bad[0]}")
            sys.exit(1)
        print(f"{level}: {len(obs)} rows, qpos {nq} and qvel {nv} wide, every observation its state's")
print("collect states: ok")
