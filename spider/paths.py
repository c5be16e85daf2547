"""Where the repository's data lives (models/, built-in worlds, routes)."""

from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MODELS_DIR = ROOT / "models"
WORLDS_DIR = MODELS_DIR / "worlds"
DEFAULT_DESCRIPTION = MODELS_DIR / "spider.yaml"
ROUTES_DIR = Path(__file__).resolve().parent / "routes"
REPERTOIRE_DIR = ROOT / "data" / "repertoire"  # the intact robot's gait repertoire, built in the twin by `spider repertoire`
OWN_REPERTOIRE_DIR = Path("runs/repertoire")  # where `spider repertoire --out runs/repertoire` puts a user's own


def default_repertoire() -> Path:
    """A user's own ``runs/repertoire`` when there is one, else the one shipped in data/repertoire/."""
    return OWN_REPERTOIRE_DIR if (OWN_REPERTOIRE_DIR / "archive.npz").is_file() else REPERTOIRE_DIR
