"""h5py's side of odm's dataset files (tests/data_hdf5_test.cpp).

  check-d4rl FILE N      FILE, written by odm in D4RL's layout, holds the expected numbers
  check-minari FILE N    the same for Minari's layout
  write-d4rl FILE N      writes D4RL's exact layout as d4rl's own files have it (float32 columns,
                         bool flags, no odm metadata) for odm to read

The numbers follow cell() in tests/support/data_fixtures.hpp: (7 i + 13 j + 29 salt) % 97 / 8 - 6,
exact in float32. Episodes: the flags odm wrote are checked for consistency with the layout; the
h5py-written file ends an episode every 10 steps (timeouts) and terminates at row 24.
Exit 0 when every number matches; 77 when h5py is missing.
"""
import sys

try:
    import h5py
    import numpy as np
except ImportError:
    sys.exit(77)


def cell(rows, cols, salt):
    i = np.arange(rows)[:, None]
    j = np.arange(cols)[None, :]
    return ((i * 7 + j * 13 + salt * 29) % 97).astype(np.float32) / np.float32(8) - np.float32(6)


def expect(name, got, want):
    if got.shape != want.shape or not np.array_equal(got, want):
        print(f"{name}: got {got.dtype} {got.shape}, expected {want.dtype} {want.shape}; "
              f"first difference at {np.argwhere(got != want)[:1] if got.shape == want.shape else '-'}")
        sys.exit(1)


def check_d4rl(path, n):
    with h5py.File(path, "r") as f:
        ns = f["observations"].shape[1]
        na = f["actions"].shape[1]
        for key, dtype in [("observations", np.float32), ("actions", np.float32),
                           ("rewards", np.float32), ("next_observations", np.float32),
                           ("terminals", np.bool_), ("timeouts", np.bool_),
                           ("infos/qpos", np.float32), ("infos/qvel", np.float32)]:
            if f[key].dtype != dtype:
                print(f"{key} has dtype {f[key].dtype}, expected {np.dtype(dtype)}")
                sys.exit(1)
        expect("observations", f["observations"][:], cell(n, ns, 1))
        # Inside an episode the next observation is the next row's (the test makes them so).
        ends = f["terminals"][:] | f["timeouts"][:]
        nxt = cell(n, ns, 2)
        inside = np.flatnonzero(~ends[:-1])
        nxt[inside] = cell(n, ns, 1)[inside + 1]
        expect("next_observations", f["next_observations"][:], nxt)
        expect("actions", f["actions"][:], cell(n, na, 3) / np.float32(8))
        expect("rewards", f["rewards"][:], cell(n, 1, 4)[:, 0])
        expect("infos/qpos", f["infos/qpos"][:], cell(n, 4, 5))
        expect("infos/qvel", f["infos/qvel"][:], cell(n, 3, 6))
        episodes = int(ends.sum()) + (0 if ends[-1] else 1)
        m = f["metadata/odm"]
        if (m["infos/nq"][()], m["infos/nv"][()]) != (4, 3):
            print("infos/nq, infos/nv", m["infos/nq"][()], m["infos/nv"][()], "!= the widths 4, 3")
            sys.exit(1)
        if m["statistics/episodes"][()] != episodes:
            print("statistics/episodes", m["statistics/episodes"][()], "!=", episodes)
            sys.exit(1)
        K, nj = int(m["body/K"][()]), int(m["body/n"][()])
        if m["body/obs_mask"].shape != (K, nj) or m["body/flat_obs"].shape != (ns, 3):
            print("body shapes", m["body/obs_mask"].shape, m["body/flat_obs"].shape)
            sys.exit(1)
        mean = f["observations"][:].astype(np.float64).mean(axis=0)
        if not np.allclose(m["statistics/obs_mean"][:], mean, rtol=0, atol=1e-9):
            print("statistics/obs_mean differs from the data's mean")
            sys.exit(1)
        print(f"h5py read {path}: {n} steps, {episodes} episodes, body {m['body/name'][()].decode()} "
              f"K={K}, pioneer '{m['pioneer'][()].decode()}'")


def check_minari(path, n):
    with h5py.File(path, "r") as f:
        names = sorted(f.keys(), key=lambda s: int(s.split("_")[1]))
        obs, nxt, act, rew, term, trunc, qpos, qvel = [], [], [], [], [], [], [], []
        for name in names:
            g = f[name]
            T = int(g.attrs["total_steps"])
            if g["observations"].shape[0] != T + 1 or g["rewards"].shape != (T,):
                print(name, "lengths do not agree with total_steps", T)
                sys.exit(1)
            for key, dtype in [("observations", np.float64), ("actions", np.float32),
                               ("rewards", np.float64), ("terminations", np.bool_),
                               ("truncations", np.bool_)]:
                if g[key].dtype != dtype:
                    print(f"{name}/{key} has dtype {g[key].dtype}, expected {np.dtype(dtype)}")
                    sys.exit(1)
            o = g["observations"][:]
            obs.append(o[:-1]); nxt.append(o[-1:])
            qpos.append(g["infos/qpos"][:]); qvel.append(g["infos/qvel"][:])
            act.append(g["actions"][:]); rew.append(g["rewards"][:])
            term.append(g["terminations"][:]); trunc.append(g["truncations"][:])
        o = np.concatenate(obs)
        ns = o.shape[1]
        expect("observations", o.astype(np.float32), cell(n, ns, 1))
        # Each episode's final observation is the next_observation of its last step.
        ends = np.cumsum([len(r) for r in rew]) - 1
        expect("final observations", np.concatenate(nxt).astype(np.float32), cell(n, ns, 2)[ends])
        expect("actions", np.concatenate(act), cell(n, act[0].shape[1], 3) / np.float32(8))
        expect("rewards", np.concatenate(rew).astype(np.float32), cell(n, 1, 4)[:, 0])
        expect("infos/qpos", np.concatenate(qpos), cell(n, 4, 5))
        expect("infos/qvel", np.concatenate(qvel), cell(n, 3, 6))
        if (f.attrs["odm.infos.nq"], f.attrs["odm.infos.nv"]) != (4, 3):
            print("odm.infos.nq, odm.infos.nv", f.attrs["odm.infos.nq"], f.attrs["odm.infos.nv"])
            sys.exit(1)
        print(f"h5py read {path}: {n} steps in {len(names)} episodes, body {f.attrs['odm.body.name']}")


def write_d4rl(path, n):
    ns, na = 11, 2  # the planar reacher with 2 links: n_s = 11, n_a = 2
    with h5py.File(path, "w") as f:
        f["observations"] = cell(n, ns, 1)
        f["next_observations"] = cell(n, ns, 2)
        f["actions"] = cell(n, na, 3) / np.float32(8)
        f["rewards"] = cell(n, 1, 4)[:, 0]
        terminals = np.zeros(n, dtype=np.bool_)
        terminals[24] = True
        timeouts = np.zeros(n, dtype=np.bool_)
        timeouts[9::10] = True
        f["terminals"] = terminals
        f["timeouts"] = timeouts
        f["infos/qpos"] = cell(n, 4, 5)
        f["infos/qvel"] = cell(n, 3, 6)
        f["metadata/algorithm"] = "SAC"  # as D4RL's files: metadata/* of the collecting run
    print(f"h5py wrote {path}")


mode, path, n = sys.argv[1], sys.argv[2], int(sys.argv[3])
{"check-d4rl": check_d4rl, "check-minari": check_minari, "write-d4rl": write_d4rl}[mode](path, n)
