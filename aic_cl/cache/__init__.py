"""Cache points (records): placement, their distributions over the VPLs, and lookup."""

from .cluster import cluster_keys, cluster_points, one_per_cluster
from .distributions import TECHNIQUES, alpha_max_premultiply, alpha_max_premultiply_np, record_full, record_weight_tiles
from .lookup import equal_weights, lookup_keys, nearest_records
from .records import CacheRecords, place_random, record_radius

__all__ = ["cluster_keys", "cluster_points", "one_per_cluster", "record_full", "TECHNIQUES", "CacheRecords", "place_random", "record_radius", "record_weight_tiles",
           "alpha_max_premultiply", "alpha_max_premultiply_np", "lookup_keys", "nearest_records", "equal_weights"]
