"""Cache points (cache points): placement, their distributions over the VPLs, and lookup."""

from .cluster import (cluster_keys, cluster_labels, cluster_order, cluster_points, cluster_points_thresholds,
                      one_per_cluster)
from .distributions import (TECHNIQUES, alpha_max_mixture, alpha_max_mixture_np, alpha_max_premultiply,
                            alpha_max_premultiply_np, cache_point_contributions, technique_weight_tiles)
from .lookup import equal_weights, lookup_keys, nearest_cache_points
from .cache_points import CachePoints, place_random, cache_point_radius

__all__ = ["cluster_keys", "cluster_labels", "cluster_order", "cluster_points", "cluster_points_thresholds",
           "one_per_cluster", "cache_point_contributions", "TECHNIQUES", "CachePoints", "place_random",
           "cache_point_radius", "technique_weight_tiles",
           "alpha_max_premultiply", "alpha_max_premultiply_np", "alpha_max_mixture", "alpha_max_mixture_np",
           "lookup_keys", "nearest_cache_points", "equal_weights"]
