"""Where the repository's data lives (models/, built-in worlds, routes)."""

from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MODELS_DIR = ROOT / "models"
WORLDS_DIR = MODELS_DIR / "worlds"
DEFAULT_DESCRIPTION = MODELS_DIR / "spider.yaml"
ROUTES_DIR = Path(__file__).resolve().parent / "routes"
