"""Contacts of the batched world: World's non-pushing response, read in bulk.

:class:`hrnav_env.world.World` records each touching pair in a ``pre_solve`` callback and,
in the next physics step, takes the drive velocity's component into the touching shape
away and adds a push-out that removes any overlap beyond ``contact_slop`` within that
step (split evenly between two agents). Here no Python callback runs inside pymunk: after
each ``Space.step`` one ``pymunk.batch.get_space_arbiters`` call returns every cached
arbiter's bodies, normal, first contact distance and contact count. Arbiters with no
contact (pymunk keeps separated pairs cached for ``collision_persistence`` steps) and
pairs of bodies of different envs are dropped; what is left are the contacts pre_solve
would have seen, with the same normal and depth (same Chipmunk fields).

Applying them is vectorised over bodies: each body's records are sorted like World's
tuples ``(n_x, n_y, push)`` (pymunk's arbiter order is history-dependent) and applied in
passes, pass ``j`` handling every body's ``j``-th record, so the sequential per-body
projection is kept exactly. Only active contacts are touched; with none it costs one
pymunk call and a length test.

Pedestrian-pedestrian contacts (K > 1) get the robot-pedestrian rule: both slide, the
overlap push is split evenly.
"""

from __future__ import annotations

import numpy as np
import pymunk.batch as pb

_FIELDS = (pb.ArbiterFields.BODY_A_ID | pb.ArbiterFields.BODY_B_ID | pb.ArbiterFields.NORMAL
           | pb.ArbiterFields.DISTANCE_1 | pb.ArbiterFields.CONTACT_COUNT)
_LAYOUT = pb.get_arbiter_layout(_FIELDS)


_NO_ROWS = np.zeros(0, np.int64)
_NO_VALUES = np.zeros(0)
#: The normal's sign for body A and for body B of an arbiter.
_SIDES = np.array([1.0, -1.0])
#: The pass selections of records with one per row: all of them at once (views, no copy).
_ONE_PASS = (slice(None),)


class _Records:
    """Pending contact records of one kind of body: rows, unit normals into the touching
    shape and push-out speeds (m/s), sorted per row in World's order."""

    def __init__(self):
        self.clear()

    def clear(self) -> None:
        """No records (the empty arrays are shared: nothing writes into them)."""
        self.rows = self.touched = _NO_ROWS
        self.nx = self.ny = self.push = _NO_VALUES
        self.passes = ()

    def set(self, rows, nx, ny, push):
        n = len(rows)
        if not n:
            self.clear()
            return
        if n <= 64 and len(set(rows.tolist())) == n:
            # one record per row (the common case): no order within a row to keep, and
            # rows are projected independently, so the records stay as they come
            self.rows, self.nx, self.ny, self.push = rows, nx, ny, push
            self.passes, self.touched = _ONE_PASS, rows
            return
        order = np.lexsort((push, ny, nx, rows))
        self.rows, self.nx, self.ny, self.push = rows[order], nx[order], ny[order], push[order]
        # concatenate, not np.r_ (the same bool array at a third of the cost)
        start = np.concatenate(([True], self.rows[1:] != self.rows[:-1]))
        first = np.maximum.accumulate(np.where(start, np.arange(n), 0))
        rank = np.arange(n) - first  # each record's place among its row's
        last = int(rank.max())
        # pass j: every row's j-th record (the selections of :meth:`apply`)
        self.passes = _ONE_PASS if last == 0 else tuple(rank == j for j in range(last + 1))
        self.touched = self.rows[start]  # the distinct rows, sorted (np.unique's result)

    def drop_rows(self, keep_mask_of_rows: np.ndarray) -> None:
        """Keep only records whose row has ``keep_mask_of_rows[row]`` True."""
        keep = keep_mask_of_rows[self.rows]
        if not keep.all():
            self.set(self.rows[keep], self.nx[keep], self.ny[keep], self.push[keep])

    def apply(self, vx: np.ndarray, vy: np.ndarray) -> np.ndarray:
        """Project the flat velocity arrays ``vx``/``vy`` (in place) and consume the
        records; returns the rows that had any."""
        rows = self.rows
        if not len(rows):
            return rows
        for sel in self.passes:
            r, cx, cy, push = rows[sel], self.nx[sel], self.ny[sel], self.push[sel]
            ux, uy = vx[r], vy[r]
            dd = ux * cx + uy * cy
            into = dd > 0.0
            ux = np.where(into, ux - dd * cx, ux)
            uy = np.where(into, uy - dd * cy, uy)
            vx[r] = ux - push * cx
            vy[r] = uy - push * cy
        touched = self.touched
        self.clear()
        return touched


class ContactReader:
    """Reads a space's arbiters after a step and turns them into records for the next one.

    ``body_ids`` lists the pymunk ids of the robot bodies (row ``i`` = env ``i``) followed
    by the pedestrian bodies (row ``N + i K + k``); ``static_id`` is the wall body's id.
    """

    def __init__(self, space, n: int, k: int, body_ids, static_id: int, slop: float,
                 dt: float):
        self.space, self.n, self.k = space, n, k
        ids = np.asarray(body_ids, dtype=np.uint64)
        self._order = np.argsort(ids)
        self._sorted = ids[self._order]
        self._static = np.uint64(static_id)
        rows = np.arange(n + n * k)
        # the env of each body row, and one more entry that row -1 (the wall) reads
        self._env_of_row = np.append(np.where(rows < n, rows, (rows - n) // max(k, 1)), -1)
        self._slop = float(slop)
        self._rate = 1.0 / float(dt)
        self._buf = pb.Buffer()
        ia, ib, self._ic = (_LAYOUT[f][0] for f in (
            pb.ArbiterFields.BODY_A_ID, pb.ArbiterFields.BODY_B_ID,
            pb.ArbiterFields.CONTACT_COUNT))
        self._iab = [ia, ib]
        self._fn, self._fd = (_LAYOUT[f][0] for f in (
            pb.ArbiterFields.NORMAL, pb.ArbiterFields.DISTANCE_1))
        self._istride, self._fstride = _LAYOUT.int_stride, _LAYOUT.float_stride
        self.robot = _Records()  # rows 0..N-1
        self.ped = _Records()    # rows 0..N*K-1 (pedestrian index i*K + k)

    def _rows_of(self, ids: np.ndarray) -> np.ndarray:
        """Body rows of pymunk ids; -1 for the static (wall) body."""
        pos = np.searchsorted(self._sorted, ids)
        pos = np.minimum(pos, len(self._sorted) - 1)
        found = self._sorted[pos] == ids
        return np.where(found, self._order[pos], -1)

    def _push(self, depth: np.ndarray) -> np.ndarray:
        over = -depth - self._slop
        return np.where(over > 0.0, over * self._rate, 0.0)

    def collect(self, collided: np.ndarray, hit_wall: np.ndarray) -> None:
        """Read the arbiters of the last ``Space.step``; raise the envs' ``collided`` /
        ``hit_wall`` flags (in place) and store the records for the next step."""
        buf = self._buf
        buf.clear()
        pb.get_space_arbiters(self.space, _FIELDS, buf)
        ints = np.frombuffer(buf.int_buf(), dtype=np.uintp)
        if not len(ints):
            return
        ints = ints.reshape(-1, self._istride)
        flts = np.frombuffer(buf.float_buf(), dtype=np.float64).reshape(-1, self._fstride)
        live = ints[:, self._ic] > 0
        if not live.all():
            ints, flts = ints[live], flts[live]
            if not len(ints):
                return
        ab = self._rows_of(ints[:, self._iab].astype(np.uint64))  # (m, 2): body A, B
        nx, ny = flts[:, self._fn], flts[:, self._fn + 1]
        push = self._push(flts[:, self._fd])
        n = self.n
        wall = ab < 0
        walled = wall[:, 0] | wall[:, 1]
        env = self._env_of_row[ab]  # a wall's entry is never compared: walled decides
        same = walled | (env[:, 0] == env[:, 1])
        # two agents split the push-out; an agent against a wall takes all of it
        half = np.where(walled, push, 0.5 * push)
        # one record per agent side, (m, 2) -> the kept sides: body A moves against n,
        # body B against -n (records are sorted per row later, so their order is free)
        keep = ~wall & same[:, None]
        rows = ab[keep]
        cx = (nx[:, None] * _SIDES)[keep]
        cy = (ny[:, None] * _SIDES)[keep]
        pp = np.broadcast_to(half[:, None], keep.shape)[keep]
        other = ab[:, ::-1][keep]
        is_robot = rows < n
        if is_robot.any():
            r = rows[is_robot]
            o = other[is_robot]
            with_ped = o >= n
            collided[r[with_ped]] = True
            hit_wall[r[o < 0]] = True
            self.robot.set(r, cx[is_robot], cy[is_robot], pp[is_robot])
        ped = ~is_robot
        if ped.any():
            self.ped.set(rows[ped] - n, cx[ped], cy[ped], pp[ped])

    def forget(self, reset_envs: np.ndarray) -> None:
        """Drop the pending records of the envs in the bool mask ``reset_envs`` (N,)."""
        keep = ~reset_envs
        self.robot.drop_rows(keep)
        self.ped.drop_rows(np.repeat(keep, self.k))
