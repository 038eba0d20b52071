#include "map_option_table.h"

namespace gpmap::map_internal {
namespace {

using Value = MapOptionField::Value;

// One row: section, key, the member of OccupancyMapOptions, the snapshot version, a comment.
#define GPMAP_OPTION(section, key, member, since, comment)                                  \
  MapOptionField {                                                                          \
    section, key, comment, since, [](OccupancyMapOptions& o) -> Value { return &o.member; } \
  }

const MapOptionField kFields[] = {
    GPMAP_OPTION("sensor", "free_end_margin", sensor.free_end_margin, 1,
                 "metres short of the return where free space ends"),
    GPMAP_OPTION("sensor", "usable_range", sensor.usable_range, 1,
                 "0 drops no-return readings; > 0: free space up to it"),
    GPMAP_OPTION("sensor", "beam_stride", sensor.beam_stride, 1, "use every n-th beam"),
    GPMAP_OPTION("sensor", "min_travel", sensor.min_travel, 1,
                 "metres the sensor moves between used scans; 0: every scan"),
    GPMAP_OPTION("", "kernel", kernel, 1, "kernel_spec.h syntax; the thesis's table 5.1"),
    GPMAP_OPTION("", "noise_variance", noise_variance, 1, ""),
    GPMAP_OPTION("", "alpha", calibration.alpha, 1, "probit calibration (eq 4.4)"),
    GPMAP_OPTION("", "beta", calibration.beta, 1, ""),
    GPMAP_OPTION("", "tile_size", tile_size, 1, "metres, side of a level-0 tile"),
    GPMAP_OPTION("", "max_split_depth", max_split_depth, 1,
                 "a full submap splits in four, at most this many times"),
    GPMAP_OPTION("", "committee_margin", committee_margin, 1,
                 "metres: a query asks every submap this near"),
    GPMAP_OPTION("", "free_space", free_space, 1, "free beams as points or segments"),
    GPMAP_OPTION("", "free_point_spacing", free_point_spacing, 1, "metres, points"),
    GPMAP_OPTION("", "max_segment_length", max_segment_length, 1, "metres, segments"),
    GPMAP_OPTION("", "kl_threshold", submap.kl_threshold, 1, "active sampling; 0 keeps everything"),
    GPMAP_OPTION("", "max_observations", submap.max_observations, 1, "per submap"),
    GPMAP_OPTION("", "fusion", fusion, 1, "the committee"),
    GPMAP_OPTION("", "max_full_fusion_points", max_full_fusion_points, 1,
                 "full fusion: points per query, at most"),
    GPMAP_OPTION("", "occupied_threshold", occupied_threshold, 1, "p at or above: occupied"),
    GPMAP_OPTION("", "free_threshold", free_threshold, 1, "p at or below: free"),
    GPMAP_OPTION("quadrature", "nodes_per_length_scale", quadrature.nodes_per_length_scale, 1,
                 "along a segment"),
    GPMAP_OPTION("quadrature", "min_order", quadrature.min_order, 1, ""),
    GPMAP_OPTION("quadrature", "max_order", quadrature.max_order, 1, ""),
    GPMAP_OPTION("quadrature", "use_closed_forms", quadrature.use_closed_forms, 1,
                 "for squared-exponential terms"),
    GPMAP_OPTION("", "training_reservoir_scans", training_reservoir_scans, 1,
                 "scans sampled for training"),
    GPMAP_OPTION("classes", "num_classes", classes.num_classes, 2,
                 "0: off; 2..255 (scans' beam_classes 1..N)"),
    GPMAP_OPTION("classes", "kernel", classes.kernel, 2, ""),
    GPMAP_OPTION("classes", "min_spacing", classes.min_spacing, 2,
                 "metres between kept hits of a class"),
    GPMAP_OPTION("classes", "margin", classes.margin, 2, "metres of neighbours a tile's GP sees"),
    GPMAP_OPTION("classes", "max_points_per_tile", classes.max_points_per_tile, 2, ""),
    GPMAP_OPTION("non_stationary", "enabled", non_stationary.enabled, 3,
                 "needs a single isotropic kernel and free_space points"),
    GPMAP_OPTION("non_stationary", "support_per_side", non_stationary.support_per_side, 3,
                 "support points per tile: its square"),
    GPMAP_OPTION("non_stationary", "prior_variance", non_stationary.prior_variance, 3,
                 "of the log-length offsets"),
    GPMAP_OPTION("non_stationary", "correlation_length", non_stationary.correlation_length, 3,
                 "metres, of the length process"),
    GPMAP_OPTION("non_stationary", "process_noise", non_stationary.process_noise, 3, ""),
    GPMAP_OPTION("non_stationary", "max_log_offset", non_stationary.max_log_offset, 3, ""),
    GPMAP_OPTION("non_stationary", "min_observations", non_stationary.min_observations, 3, ""),
    GPMAP_OPTION("non_stationary", "max_observations", non_stationary.max_observations, 3,
                 "sampled per tile for learning"),
    GPMAP_OPTION("non_stationary", "max_evaluations", non_stationary.max_evaluations, 3,
                 "per tile"),
    GPMAP_OPTION("sensor", "max_range", sensor.max_range, 4,
                 "metres: longer readings are no-return"),
    GPMAP_OPTION("", "max_extent", max_extent, 4, "metres: a pose beyond +-max_extent is refused"),
    GPMAP_OPTION("", "max_beams_per_scan", max_beams_per_scan, 4, "readings per scan, at most"),
    GPMAP_OPTION("", "max_candidates_per_scan", max_candidates_per_scan, 4,
                 "observations one scan may make, at most"),
    GPMAP_OPTION("held_out_calibration", "enabled", held_out_calibration.enabled, 5,
                 "fit alpha, beta on each scan predicted before it is inserted"),
    GPMAP_OPTION("held_out_calibration", "beam_stride", held_out_calibration.beam_stride, 5,
                 "predict every n-th used beam"),
    GPMAP_OPTION("held_out_calibration", "capacity", held_out_calibration.capacity, 5,
                 "predictions kept, the latest"),
    GPMAP_OPTION("held_out_calibration", "refit_every_scans",
                 held_out_calibration.refit_every_scans, 5, ""),
    GPMAP_OPTION("held_out_calibration", "min_per_label", held_out_calibration.min_per_label, 5,
                 "records of each label before the first fit"),
    GPMAP_OPTION("held_out_calibration", "max_alpha", held_out_calibration.max_alpha, 5, ""),
    GPMAP_OPTION("", "memory_budget", memory_budget, 6,
                 "bytes of Cholesky factors kept in memory; 0: no budget"),
    GPMAP_OPTION("evidence", "enabled", evidence.enabled, 7,
                 "pool the GP's p with kernel-weighted counts of every beam"),
    GPMAP_OPTION("evidence", "resolution", evidence.resolution, 7, "metres, the cells"),
    GPMAP_OPTION("evidence", "length", evidence.length, 7, "metres, the sparse kernel's support"),
    GPMAP_OPTION("evidence", "free_spacing", evidence.free_spacing, 7,
                 "metres between free points along a beam"),
    GPMAP_OPTION("evidence", "downsample", evidence.downsample, 7,
                 "metres: a scan's points averaged per voxel; 0: not"),
    GPMAP_OPTION("evidence", "prior", evidence.prior, 7, "pseudo-counts of each label per cell"),
    GPMAP_OPTION("evidence", "weight", evidence.weight, 7,
                 "of the counts in the pool; the GP's is 1 - weight (the start, with fit_weight)"),
    GPMAP_OPTION("evidence", "fit_weight", evidence.fit_weight, 7,
                 "fit the weight with alpha and beta on the held-out records"),
    GPMAP_OPTION("evidence", "max_bytes", evidence.max_bytes, 7,
                 "of cells at most; beyond it new places add nothing"),
};

#undef GPMAP_OPTION

const MapOptionSection kSections[] = {
    {"", ""},
    {"classes", "what occupies a point, from labelled beams"},
    {"non_stationary", "local length scales per tile, learned by training"},
    {"sensor", "how a beam becomes observations"},
    {"quadrature", "integrals over free segments"},
    {"held_out_calibration", "alpha, beta fitted to each scan predicted before it is inserted"},
    {"evidence", "counts of every beam pooled with the GP (BGKOctoMap's inference)"},
};

}  // namespace

std::span<const MapOptionField> MapOptionFields() { return kFields; }

std::span<const MapOptionSection> MapOptionSections() { return kSections; }

}  // namespace gpmap::map_internal
