"""KITTI-comparison statistics: streaming histograms of flow, occlusion structure, distances, plots.

The paper (its Fig. 4) argues that its data is realistic by comparing log histograms of the flow
direction and of the horizontal derivative du/dx with KITTI 2015. This package computes those and a
few more, for our samples and for KITTI ground truth, on fixed bins shared by every source:

``histograms``  bins, histograms and accumulators (what is counted, and how partials merge)
``samples``     counting our samples (streaming; joblib workers)
``kitti``       finding and counting KITTI flow PNGs
``compare``     distances between histograms (Jensen-Shannon, Wasserstein)
``plots``       the PNG plots
``run``         :func:`run_stats` (``asdflow-gt stats``) and the stats.json document
``images``      image statistics (gradients, power spectrum, saturation, brightness) of RGB pictures
``realism``     :func:`realism_report` (``asdflow-gt realism``, ``make realism``): the town vs all KITTI GT

Every public name of these modules is importable from here (``from asdflow_gt.stats import X``).
"""
from .compare import distances, js_divergence, kitti_distances, wasserstein
from .histograms import (DIRECTION_BINS, DUDX_BINS, DUDY_BINS, FLOW_BINS, MAGNITUDE_BINS, OCCLUDED_FRACTION_BINS,
                         OURS, SOURCES, Bins, FlowStats, Histogram, OcclusionStats, StatsAccumulator)
from .kitti import accumulate_kitti, kitti_flow_files
from .plots import plot_report
from .images import (IMAGE_HISTOGRAMS, IMAGE_STATISTICS, ImageStats, brightness_histogram, gradient_histogram, grey,
                     image_distances, saturation_histogram, spectrum_slope)
from .realism import (ABOVE_VIEW_DEG, HISTOGRAMS, KITTI_K, LIDAR_ABOVE_CAMERA_M, LIDAR_BEHIND_CAMERA_M,
                      LIDAR_ELEVATION_DEG, LIDAR_RANGE_M, REALISM_FORMAT, TARGETS, VEHICLE_CLASSES, above_view_rows,
                      kitti_ground_truth, kitti_images, lidar_mask, lidar_position, lidar_sees, parse_seeds,
                      realism_report, realism_table, sky_mask, town_flow_stats)
from .run import STATS_FORMAT, report, run_stats
from .samples import accumulate_samples, sample_stats

__all__ = ["ABOVE_VIEW_DEG", "Bins", "DIRECTION_BINS", "DUDX_BINS", "DUDY_BINS", "FLOW_BINS", "FlowStats", "HISTOGRAMS", "Histogram",
           "IMAGE_HISTOGRAMS", "IMAGE_STATISTICS", "ImageStats", "KITTI_K", "LIDAR_ABOVE_CAMERA_M",
           "LIDAR_BEHIND_CAMERA_M", "LIDAR_ELEVATION_DEG", "LIDAR_RANGE_M", "MAGNITUDE_BINS", "OCCLUDED_FRACTION_BINS", "OURS", "OcclusionStats", "REALISM_FORMAT", "SOURCES",
           "STATS_FORMAT", "StatsAccumulator", "TARGETS", "VEHICLE_CLASSES", "above_view_rows", "accumulate_kitti", "accumulate_samples", "distances",
           "js_divergence", "kitti_distances", "kitti_flow_files", "kitti_ground_truth", "kitti_images", "lidar_mask",
           "lidar_position", "lidar_sees", "parse_seeds", "plot_report", "brightness_histogram", "gradient_histogram",
           "grey", "image_distances", "saturation_histogram", "spectrum_slope",
           "realism_report", "realism_table", "report", "run_stats", "sample_stats", "sky_mask", "town_flow_stats",
           "wasserstein"]
