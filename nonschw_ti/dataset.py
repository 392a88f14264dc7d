"""Reading a scan's MCAP journal back as numpy arrays (no re-running)."""
from __future__ import annotations

import dataclasses
import json
import pathlib

import numpy as np

from . import storage
from .errors import NonschwError

ORBIT_FIELDS = ("fli", "lyapunov", "megno", "status", "steps", "w", "tau", "max_dj", "final_dj", "crossings",
                "r0", "pr0", "E", "L", "Q", "k0", "k1", "k2", "k3", "panel", "member")


@dataclasses.dataclass
class Dataset:
    """A stored scan.

    Attributes:
        path, meta (the last /scan/meta as a dict), spec (the resolved spec as a dict),
        n_orbits, present (N,) bool: orbits whose tile is in the file;
        per-orbit arrays (N,) named as in ``ORBIT_FIELDS`` (NaN / -1 where not present);
        sections: {orbit: {r, p_r, w, tau, dJ, theta, p_theta, crossings}};
        samples: {orbit: {w, tau, dJ, r, theta, p_r, p_theta, fli, megno, scheme, step}};
        tiles: sorted tile indices present; truncated: the file was cut short;
        digest: SHA-256 of the data messages (equal digests = bit-identical data).
    """

    path: pathlib.Path
    meta: dict
    spec: dict
    n_orbits: int
    present: np.ndarray
    arrays: dict
    sections: dict
    samples: dict
    tiles: list
    truncated: bool
    digest: str
    timing: dict

    def __getattr__(self, name):
        arrays = self.__dict__.get("arrays", {})
        if name in arrays:
            return arrays[name]
        raise AttributeError(name)

    @property
    def name(self) -> str:
        return self.meta["name"]

    @property
    def kind(self) -> str:
        return self.meta["kind"]

    @property
    def complete(self) -> bool:
        return bool(self.meta.get("complete")) and bool(self.present.all())

    @property
    def axes(self) -> list[dict]:
        return self.spec["axes"]

    @property
    def threshold(self) -> float:
        return float(self.spec["indicator"]["threshold"])

    @property
    def grid_shape(self) -> tuple:
        return tuple(int(g) for g in self.meta["grid_shape"])

    def grid(self, name: str) -> np.ndarray:
        """A per-orbit array reshaped to the axes grid (FLI scans: one orbit per grid point)."""
        if self.kind != "fli":
            raise NonschwError(f"{self.path}: grid() is for FLI scans; this is a {self.kind} run")
        return self.arrays[name].reshape(self.grid_shape)

    def classification(self) -> np.ndarray:
        """'chaotic' / 'regular' / 'n/a' per orbit (FLI >= threshold)."""
        from .indicators import classify

        return classify(self.arrays["fli"], self.threshold)


def read_dataset(path, *, tolerate_truncation: bool = True) -> Dataset:
    """Read a scan journal. Raises ``storage.JournalError`` (one line) for unreadable files."""
    path = pathlib.Path(path)
    contents = storage.read_journal(path, tolerate_truncation=tolerate_truncation)
    metas = [m for t, m, _ in contents.messages if t == "/scan/meta"]
    if not metas:
        raise storage.JournalError(f"{path}: holds no /scan/meta; not a scan journal")
    meta = storage.message_arrays(metas[-1])
    spec = json.loads(meta["spec_json"])
    n = int(meta["n_orbits"])
    arrays = {k: np.full(n, np.nan) for k in ORBIT_FIELDS}
    for k in ("status", "steps", "crossings", "panel", "member"):
        arrays[k] = np.full(n, -1, dtype=np.int64)
    present = np.zeros(n, dtype=bool)
    sections, samples, tiles, timing = {}, {}, set(), {}
    for topic, msg, _ in contents.messages:
        if topic == "/scan/tile":
            d = storage.message_arrays(msg)
            o = d["orbit"]
            if o.size and (o.min() < 0 or o.max() >= n):
                raise storage.JournalError(f"{path}: tile {d['tile']} names orbits outside 0..{n - 1}")
            for k in ORBIT_FIELDS:
                arrays[k][o] = d[k]
            present[o] = True
            tiles.add(int(d["tile"]))
        elif topic == "/section/points":
            d = storage.message_arrays(msg)
            sections[int(d["orbit"])] = {"r": d["r"], "p_r": d["p_r"], "w": d["w"], "tau": d["tau"], "dJ": d["dj"],
                                         "theta": d["theta"], "p_theta": d["p_theta"], "crossings": d["crossings"],
                                         "r0": d["r0"], "panel": d["panel"], "member": d["member"],
                                         "status": d["status"]}
        elif topic == "/orbit/samples":
            d = storage.message_arrays(msg)
            samples[int(d["orbit"])] = {"w": d["w"], "tau": d["tau"], "dJ": d["dj"], "r": d["r"], "theta": d["theta"],
                                        "p_r": d["p_r"], "p_theta": d["p_theta"], "fli": d["fli"], "megno": d["megno"],
                                        "scheme": d["scheme"], "step": d["step"], "r0": d["r0"],
                                        "panel": d["panel"], "member": d["member"], "status": d["status"]}
        elif topic == "/scan/timing":
            timing[int(msg.tile)] = float(msg.wall_s)
    return Dataset(path=path, meta=meta, spec=spec, n_orbits=n, present=present, arrays=arrays, sections=sections,
                   samples=samples, tiles=sorted(tiles), truncated=contents.truncated,
                   digest=storage.data_digest(contents.messages), timing=timing)
