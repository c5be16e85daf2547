"""MAP-Elites (Mouret & Clune 2015) over gait genomes: the archive, its cells, its variation, its checkpoint file.

Behaviour descriptor, after Cully et al. 2015's leg-contact duty: for each of the 8 legs, the
fraction of the measured walk its foot touched the floor, in ``BINS`` = 5 bins of width 0.2
(``[0, 0.2), ..., [0.8, 1]``). That gives 5^8 = 390 625 cells; the genome's duty range
(0.35-0.9) and the sim's slips and stumbles make most legs land in bins 1-4, so at least
4^8 = 65 536 cells are reachable (bin 0 on a leg is a leg that barely touches: a lost leg).
Each cell keeps its elite: the best-performing genome whose walk fell in it (a fall never enters).

Variation is Vassiliades & Mouret 2018's iso+line operator: child = x_i + s_iso N(0, I) +
s_line (x_j - x_i) N(0, 1), two random elites, the phase offsets wrapping around the cycle and
everything else clipped to [0, 1].
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

N_LEGS = 8
BINS = 5
N_CELLS = BINS**N_LEGS
SIGMA_ISO = 0.04
SIGMA_LINE = 0.2
RANDOM_FRACTION = 0.05  # children drawn uniformly at random instead of from elites (keeps exploring)
WRAPPED = slice(0, 8)  # genome entries that are phases (wrap around instead of clipping)


def cell_of(descriptor: np.ndarray) -> np.ndarray:
    """Descriptor(s) (..., 8) in [0, 1] -> cell index (...,) in [0, 5^8): leg i's bin is digit i in base 5."""
    bins = np.clip(np.floor(np.asarray(descriptor, dtype=float) * BINS), 0, BINS - 1).astype(np.int64)
    return (bins * BINS ** np.arange(N_LEGS)).sum(axis=-1)


def bins_of(cells: np.ndarray) -> np.ndarray:
    """Cell index(es) (...,) -> per-leg bins (..., 8)."""
    cells = np.asarray(cells, dtype=np.int64)
    return (cells[..., None] // BINS ** np.arange(N_LEGS)) % BINS


def cell_centres(cells: np.ndarray) -> np.ndarray:
    """Cell index(es) -> the centre of each cell in descriptor space (..., 8)."""
    return (bins_of(cells) + 0.5) / BINS


@dataclass
class Archive:
    """The elites, one per filled cell, and how many evaluations made them."""

    genome_size: int
    elites: dict[int, int] = field(default_factory=dict)  # cell -> row in the arrays
    genomes: list[np.ndarray] = field(default_factory=list)
    descriptors: list[np.ndarray] = field(default_factory=list)
    performance: list[float] = field(default_factory=list)
    evaluations: int = 0

    def __len__(self) -> int:
        return len(self.elites)

    def add(self, genome: np.ndarray, descriptor: np.ndarray, performance: float) -> bool:
        """Count one evaluation; keep it if its cell is empty or it beats the cell's elite. True if kept."""
        self.evaluations += 1
        if not np.isfinite(performance):
            return False
        cell = int(cell_of(descriptor))
        row = self.elites.get(cell)
        if row is not None and self.performance[row] >= performance:
            return False
        entry = (np.asarray(genome, dtype=float).copy(), np.asarray(descriptor, dtype=float).copy(), float(performance))
        if row is None:
            self.elites[cell] = len(self.genomes)
            self.genomes.append(entry[0])
            self.descriptors.append(entry[1])
            self.performance.append(entry[2])
        else:
            self.genomes[row], self.descriptors[row], self.performance[row] = entry
        return True

    def arrays(self) -> dict[str, np.ndarray]:
        """cells (n,), genomes (n, G), descriptors (n, 8), performance (n,): the elites in cell order."""
        cells = np.array(sorted(self.elites), dtype=np.int64)
        rows = [self.elites[int(c)] for c in cells]
        return {
            "cells": cells,
            "genomes": np.array([self.genomes[r] for r in rows]).reshape(len(rows), self.genome_size),
            "descriptors": np.array([self.descriptors[r] for r in rows]).reshape(len(rows), N_LEGS),
            "performance": np.array([self.performance[r] for r in rows], dtype=float),
        }

    def best(self) -> tuple[int, np.ndarray, float] | None:
        """(cell, genome, performance) of the best elite, None when empty."""
        if not self.elites:
            return None
        cell = max(self.elites, key=lambda c: self.performance[self.elites[c]])
        row = self.elites[cell]
        return cell, self.genomes[row], self.performance[row]

    def children(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """``n`` new genomes (n, G) by iso+line variation of random elites (uniform random while fewer than 2)."""
        g = self.genome_size
        if len(self.genomes) < 2:
            return rng.random((n, g))
        parents = np.asarray(self.genomes)
        i, j = rng.integers(0, len(parents), n), rng.integers(0, len(parents), n)
        x, y = parents[i], parents[j]
        child = x + SIGMA_ISO * rng.standard_normal((n, g)) + SIGMA_LINE * (y - x) * rng.standard_normal((n, 1))
        fresh = rng.random(n) < RANDOM_FRACTION
        child[fresh] = rng.random((int(fresh.sum()), g))
        child[:, WRAPPED] %= 1.0
        return np.clip(child, 0.0, 1.0)


def save_archive(archive: Archive, path: Path, **extra: float | int | str) -> None:
    """The archive as a compressed .npz (written beside and renamed: a crash never leaves half a checkpoint)."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp.npz")
    meta = {k: np.asarray(v) for k, v in extra.items()}
    np.savez_compressed(tmp, evaluations=np.int64(archive.evaluations), genome_size=np.int64(archive.genome_size),
                        **archive.arrays(), **meta)
    os.replace(tmp, path)


def load_archive(path: Path) -> tuple[Archive, dict[str, np.ndarray]]:
    """An archive saved by ``save_archive`` and the extra values saved with it; ValueError naming the file."""
    try:
        with np.load(Path(path), allow_pickle=False) as z:
            data = {k: z[k] for k in z.files}
    except (OSError, ValueError, KeyError) as exc:
        raise ValueError(f"{path}: not a repertoire archive ({exc})") from None
    needed = {"cells", "genomes", "descriptors", "performance", "evaluations", "genome_size"}
    if not needed <= set(data):
        raise ValueError(f"{path}: not a repertoire archive (missing {', '.join(sorted(needed - set(data)))})")
    archive = Archive(genome_size=int(data["genome_size"]))
    for k, cell in enumerate(data["cells"].tolist()):
        archive.elites[int(cell)] = k
        archive.genomes.append(data["genomes"][k])
        archive.descriptors.append(data["descriptors"][k])
        archive.performance.append(float(data["performance"][k]))
    archive.evaluations = int(data["evaluations"])
    extra = {k: v for k, v in data.items() if k not in needed}
    return archive, extra
