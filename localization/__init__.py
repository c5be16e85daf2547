"""Monte Carlo localisation on a saved map (AMCL-class): the pure layer beside slam/.

Flat public API. ``Amcl`` (amcl.py) connects: motion_model.py (Nav2's omni model) ->
likelihood_field.py (distance-transform sensor model) -> particle_filter.py (kld.py, resampling.py,
free_space.py, clustering.py) -> scan_refine.py (distance-field Gauss-Newton or ICP on the map),
optionally fused over scans (local_window.py: ICP against the last scans; pose_fusion.py: the Kalman
step); map_source.py loads and checks maps.
"""

from localization.amcl import Amcl, Estimate
from localization.clustering import Cluster, clusters, weighted_stats
from localization.config import AmclConfig
from localization.free_space import FreeSpace
from localization.kld import kld_bound, kld_count
from localization.map_source import load_map
from localization.likelihood_field import LikelihoodField, subsample_beams
from localization.motion_model import OmniMotionModel
from localization.particle_filter import ParticleFilter
from localization.resampling import effective_sample_size, low_variance_indices

__all__ = [
    "Amcl", "AmclConfig", "Cluster", "Estimate", "FreeSpace", "LikelihoodField", "OmniMotionModel",
    "ParticleFilter", "clusters", "effective_sample_size", "kld_bound", "kld_count", "load_map", "low_variance_indices",
    "subsample_beams", "weighted_stats",
]
