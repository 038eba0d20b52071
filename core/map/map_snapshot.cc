// The map snapshot format (all integers and doubles little-endian, doubles IEEE-754 binary64):
//
//   "GPMAPSNP"            8 bytes
//   version               u32 (kVersion = 7; versions 1 (without classes), 2 (without
//                         length-scale fields), 3 (without scan limits), 4 (without
//                         held-out records), 5 (without the memory budget) and 6 (without
//                         the evidence layer: such a map keeps answering without one) are
//                         read too, with the defaults of what they lack; others are refused
//                         with kUnimplemented)
//   payload size          u64
//   payload               options, hyperparameters, counters, submaps (below)
//   checksum              u32 CRC-32 (zlib) of the payload
//
// payload:
//   options     every row of the option table (map_option_table.cc) in its order, those of the
//               file's version (strings as u32 length + bytes, enums and bools as u8, ints as
//               i32, 64-bit ints as i64, doubles as f64)
//   model       u32 count + f64 GP hyperparameters; f64 alpha, f64 beta, (version 7) f64
//               evidence weight
//   fields      (version 3) u32 count, then per level-0 tile in key order: i32 x, i32 y, u32 m,
//               m x f64 log-length offsets (local_length_scales.h)
//   counters    7 x i64: scans, gated, beams used, invalid, no return, candidates, refused full
//   submaps     u32 count, then per quadtree cell in key order: i32 level, i32 x, i32 y, u8 split
//               (1: replaced by its children, holds no observations), observations
//   reservoir   i64 scans seen, u64 generator state, u32 count, then count observation lists
//   held out    (version 5) u32 count, then count x (f64 mean, f64 variance, f64 weight,
//               u8 occupied, and from version 7 f64 evidence): the held-out calibration's
//               records, oldest first (held_out_calibration.h)
//   classes     (version 2) when options.classes.num_classes > 0: ClassLayer::Serialize()
//   evidence    (version 7) when options.evidence.enabled: EvidenceLayer::Serialize()
//
// The option table's `since` column says which version added which rows: version 2 the class
// layer's, 3 non_stationary's, 4 the scan limits (sensor.max_range, max_extent,
// max_beams_per_scan, max_candidates_per_scan), 5 held_out_calibration's, 6 memory_budget,
// 7 evidence's.
//
// observations: u32 n, then n times u8 is_segment, f64 start x, y, end x, y, target, noise
// variance (-1 = the model's).
//
// Factors are not stored: loading refits every submap (O(n^3) each, in parallel); under a
// memory budget the refitted factors are released again and rebuilt when a leaf is used.
#include <fcntl.h>
#include <tbb/parallel_for.h>
#include <unistd.h>
#include <zlib.h>

#include <algorithm>
#include <bit>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <span>
#include <sstream>
#include <type_traits>
#include <variant>

#include "gpmap/io/durable_file.h"
#include "gpmap/map/occupancy_map.h"
#include "map_option_table.h"
#include "occupancy_map_internal.h"

namespace gpmap {
namespace {

static_assert(std::endian::native == std::endian::little, "snapshot code assumes little-endian");

constexpr char kMagic[8] = {'G', 'P', 'M', 'A', 'P', 'S', 'N', 'P'};
constexpr std::uint32_t kVersion = 7;

class Writer {
 public:
  template <class T>
  void Put(T value) {
    static_assert(std::is_trivially_copyable_v<T>);
    const char* bytes = reinterpret_cast<const char*>(&value);
    out_.append(bytes, sizeof(T));
  }
  void PutString(const std::string& s) {
    Put<std::uint32_t>(static_cast<std::uint32_t>(s.size()));
    out_.append(s);
  }
  std::string& bytes() { return out_; }

 private:
  std::string out_;
};

class Reader {
 public:
  explicit Reader(std::string_view in) : in_(in) {}
  template <class T>
  bool Get(T* value) {
    if (in_.size() - position_ < sizeof(T)) return false;
    std::memcpy(value, in_.data() + position_, sizeof(T));
    position_ += sizeof(T);
    return true;
  }
  bool GetString(std::string* s) {
    std::uint32_t size;
    if (!Get(&size) || in_.size() - position_ < size) return false;
    s->assign(in_.data() + position_, size);
    position_ += size;
    return true;
  }
  bool done() const { return position_ == in_.size(); }
  std::string_view rest() const { return in_.substr(position_); }
  size_t remaining() const { return in_.size() - position_; }
  void Skip(size_t bytes) { position_ += bytes; }

 private:
  std::string_view in_;
  size_t position_ = 0;
};

// Every row of the option table, in its order: doubles as 8 bytes, ints as int32, bools and
// enums as one byte, strings with a u32 length.
void PutOptions(const OccupancyMapOptions& options, Writer* w) {
  OccupancyMapOptions copy = options;  // the table's accessors take a mutable struct
  for (const map_internal::MapOptionField& field : map_internal::MapOptionFields()) {
    std::visit(
        [&](auto* member) {
          using T = std::remove_pointer_t<decltype(member)>;
          if constexpr (std::is_same_v<T, std::string>) {
            w->PutString(*member);
          } else if constexpr (std::is_same_v<T, int>) {
            w->Put<std::int32_t>(*member);
          } else if constexpr (std::is_same_v<T, bool>) {
            w->Put<std::uint8_t>(*member ? 1 : 0);
          } else if constexpr (std::is_enum_v<T>) {
            w->Put<std::uint8_t>(static_cast<std::uint8_t>(*member));
          } else {
            w->Put(*member);
          }
        },
        field.member(copy));
  }
}

void PutObservations(const Observations& o, Writer* w) {
  w->Put<std::uint32_t>(static_cast<std::uint32_t>(o.size()));
  for (int i = 0; i < o.size(); ++i) {
    w->Put<std::uint8_t>(o.is_segment(i) ? 1 : 0);
    w->Put(o.start(i)[0]);
    w->Put(o.start(i)[1]);
    w->Put(o.end(i)[0]);
    w->Put(o.end(i)[1]);
    w->Put(o.target(i));
    w->Put(o.noise_variance(i));
  }
}

// `reach`: no coordinate of a stored observation lies farther from the origin on either axis
// (the map's extent plus the sensor's range); with `candidates`, no segment is shorter than
// MakeCandidates() lets a submap's be.
bool GetObservations(Reader* r, Observations* o, double reach, bool candidates) {
  std::uint32_t n;
  if (!r->Get(&n)) return false;
  for (std::uint32_t i = 0; i < n; ++i) {
    std::uint8_t segment;
    double s[2], e[2], target, noise;
    if (!r->Get(&segment) || !r->Get(&s[0]) || !r->Get(&s[1]) || !r->Get(&e[0]) || !r->Get(&e[1]) ||
        !r->Get(&target) || !r->Get(&noise)) {
      return false;
    }
    // What no map could hold: a corrupt file that happens to pass the checksum.
    if (!std::isfinite(s[0]) || !std::isfinite(s[1]) || !std::isfinite(e[0]) ||
        !std::isfinite(e[1]) || !std::isfinite(target) ||
        !(noise == -1.0 || (noise > 0.0 && std::isfinite(noise)))) {
      return false;
    }
    if (std::max({std::abs(s[0]), std::abs(s[1]), std::abs(e[0]), std::abs(e[1])}) > reach)
      return false;
    if (candidates && segment && std::hypot(e[0] - s[0], e[1] - s[1]) <= 1e-10) return false;
    if (segment)
      o->AddSegment(s, e, target, noise);
    else
      o->AddPoint(s, target, noise);
  }
  return true;
}

// An enum stored as one byte: false for a value outside its names.
template <class Enum>
bool GetEnum(Reader* r, std::span<const EnumName<Enum>> names, Enum* value) {
  std::uint8_t stored;
  if (!r->Get(&stored) || stored >= names.size()) return false;
  *value = static_cast<Enum>(stored);
  return true;
}

// The rows PutOptions() writes, as far as `version` had them.
bool GetOptions(Reader* r, std::uint32_t version, OccupancyMapOptions* o) {
  for (const map_internal::MapOptionField& field : map_internal::MapOptionFields()) {
    if (static_cast<std::uint32_t>(field.since) > version) continue;
    const map_internal::MapOptionField::Value value = field.member(*o);
    bool ok;
    if (auto* p = std::get_if<FreeSpaceModel*>(&value)) {
      ok = GetEnum<FreeSpaceModel>(r, kFreeSpaceModelNames, *p);
    } else if (auto* p = std::get_if<FusionKind*>(&value)) {
      ok = GetEnum<FusionKind>(r, kFusionKindNames, *p);
    } else {
      ok = std::visit(
          [&](auto* member) {
            using T = std::remove_pointer_t<decltype(member)>;
            if constexpr (std::is_same_v<T, std::string>) {
              return r->GetString(member);
            } else if constexpr (std::is_same_v<T, int>) {
              std::int32_t stored;
              if (!r->Get(&stored)) return false;
              *member = stored;
              return true;
            } else if constexpr (std::is_same_v<T, bool>) {
              std::uint8_t stored;
              if (!r->Get(&stored)) return false;
              *member = stored != 0;
              return true;
            } else if constexpr (std::is_enum_v<T>) {
              return false;  // handled above
            } else {
              return r->Get(member);
            }
          },
          value);
    }
    if (!ok) return false;
  }
  return true;
}

std::uint32_t Checksum(std::string_view bytes) {
  uLong crc = crc32(0L, Z_NULL, 0);
  // zlib takes uInt lengths: feed large payloads in pieces.
  size_t done = 0;
  while (done < bytes.size()) {
    const size_t piece = std::min<size_t>(bytes.size() - done, 1u << 30);
    crc = crc32(crc, reinterpret_cast<const Bytef*>(bytes.data() + done), static_cast<uInt>(piece));
    done += piece;
  }
  return static_cast<std::uint32_t>(crc);
}

}  // namespace

namespace {

using map_internal::LengthScaleOffsets;
using map_internal::MapCounters;
using map_internal::MapModel;
using map_internal::MapState;
using map_internal::Tile;
using map_internal::TileKey;
using map_internal::TrainingReservoir;

void PutModel(const MapModel& model, Writer* payload) {
  const Eigen::VectorXd gp = model.prototype->GetHyperparameters();
  payload->Put<std::uint32_t>(static_cast<std::uint32_t>(gp.size()));
  for (double v : gp) payload->Put(v);
  payload->Put(model.calibration.alpha);
  payload->Put(model.calibration.beta);
  payload->Put(model.evidence_weight);
  payload->Put<std::uint32_t>(static_cast<std::uint32_t>(model.fields.size()));
  for (const auto& [tile, field] : model.fields) {
    payload->Put<std::int32_t>(tile.first);
    payload->Put<std::int32_t>(tile.second);
    payload->Put<std::uint32_t>(static_cast<std::uint32_t>(field.log_offsets.size()));
    for (double v : field.log_offsets) payload->Put(v);
  }
}

// `evidence`: the map has an evidence layer, whose weight a version 7 model stores.
absl::Status GetHyperparameters(Reader* r, std::uint32_t version, bool evidence,
                                MapHyperparameters* h) {
  std::uint32_t count;
  if (!r->Get(&count) || count > 4096) return absl::DataLossError("snapshot model is malformed");
  h->gp.resize(count);
  for (std::uint32_t i = 0; i < count; ++i) {
    if (!r->Get(&h->gp[i])) return absl::DataLossError("snapshot model is truncated");
  }
  if (!r->Get(&h->calibration.alpha) || !r->Get(&h->calibration.beta)) {
    return absl::DataLossError("snapshot model is truncated");
  }
  if (version >= 7) {
    double weight;
    if (!r->Get(&weight)) return absl::DataLossError("snapshot model is truncated");
    if (!(weight >= 0.0 && weight <= 1.0))
      return absl::DataLossError("snapshot evidence weight is not in [0, 1]");
    if (evidence) h->evidence_weight = weight;
  }
  return absl::OkStatus();
}

// Version 3 and later: the length-scale fields.
absl::Status GetFields(Reader* r, const OccupancyMapOptions& options, LengthScaleOffsets* fields) {
  std::uint32_t field_count;
  if (!r->Get(&field_count))
    return absl::DataLossError("snapshot length-scale fields are truncated");
  if (field_count > 0 && !options.non_stationary.enabled) {
    return absl::DataLossError("snapshot has length-scale fields but its map is stationary");
  }
  // support_per_side is validated only when the option is enabled: 64 bits for its square.
  const std::int64_t side = options.non_stationary.support_per_side;
  const std::uint64_t per_tile = field_count > 0 ? static_cast<std::uint64_t>(side * side) : 0;
  for (std::uint32_t f = 0; f < field_count; ++f) {
    std::int32_t x, y;
    std::uint32_t size;
    if (!r->Get(&x) || !r->Get(&y) || !r->Get(&size))
      return absl::DataLossError("snapshot length-scale field is truncated");
    if (size != per_tile)
      return absl::DataLossError("snapshot length-scale field has the wrong size");
    Eigen::VectorXd offsets(size);
    for (std::uint32_t k = 0; k < size; ++k) {
      if (!r->Get(&offsets[k]))
        return absl::DataLossError("snapshot length-scale field is truncated");
    }
    fields->emplace(std::pair<int, int>{x, y}, std::move(offsets));
  }
  return absl::OkStatus();
}

// One stored quadtree cell: its key, whether it is a split marker, its observations.
struct StoredCell {
  TileKey key;
  bool split = false;
  Observations observations{2};
};

absl::StatusOr<std::vector<StoredCell>> GetCells(Reader* r, const OccupancyMapOptions& options) {
  const double reach = options.max_extent + options.sensor.max_range;
  std::uint32_t count;
  if (!r->Get(&count)) return absl::DataLossError("snapshot submaps are truncated");
  std::vector<StoredCell> cells;
  cells.reserve(std::min<size_t>(count, r->remaining() / 17));  // each takes 17 bytes at least
  for (std::uint32_t t = 0; t < count; ++t) {
    std::int32_t level, x, y;
    std::uint8_t is_split;
    if (!r->Get(&level) || !r->Get(&x) || !r->Get(&y) || !r->Get(&is_split)) {
      return absl::DataLossError("snapshot submap is truncated");
    }
    if (level < 0 || level > options.max_split_depth) {
      return absl::DataLossError("snapshot submap has an impossible level");
    }
    StoredCell cell;
    cell.key = {level, x, y};
    cell.split = is_split != 0;
    if (!GetObservations(r, &cell.observations, reach, true))
      return absl::DataLossError("snapshot observations are truncated or not finite");
    if (cell.observations.size() > options.submap.max_observations) {
      return absl::DataLossError("snapshot submap holds more than max_observations");
    }
    cells.push_back(std::move(cell));
  }
  return cells;
}

absl::StatusOr<TrainingReservoir::State> GetReservoir(Reader* r,
                                                      const OccupancyMapOptions& options) {
  const double reach = options.max_extent + options.sensor.max_range;
  TrainingReservoir::State reservoir;
  std::uint32_t count;
  if (!r->Get(&reservoir.seen) || !r->Get(&reservoir.generator) || !r->Get(&count)) {
    return absl::DataLossError("snapshot training reservoir is truncated");
  }
  if (count > static_cast<std::uint32_t>(options.training_reservoir_scans)) {
    return absl::DataLossError(
        "snapshot training reservoir is larger than training_reservoir_scans");
  }
  for (std::uint32_t i = 0; i < count; ++i) {
    Observations scan(2);
    if (!GetObservations(r, &scan, reach, false)) {
      return absl::DataLossError("snapshot training reservoir is truncated");
    }
    reservoir.scans.push_back(std::move(scan));
  }
  return reservoir;
}

// Factorises the stored cells under the map's model and puts them in its index. Under a memory
// budget every factor is released again once it has been checked: the leaves that are used
// get theirs back.
absl::Status RestoreCells(MapState& state, std::vector<StoredCell> cells) {
  std::vector<std::shared_ptr<Tile>> built(cells.size());
  std::vector<absl::Status> statuses(cells.size());
  const std::shared_ptr<const MapModel> model = state.index.model();
  const bool release = state.index.factor_budget() > 0;
  tbb::parallel_for(0, static_cast<int>(cells.size()), [&](int t) {
    Submap submap(model->PrototypeFor(cells[t].key), state.options.submap);
    statuses[t] = submap.Load(cells[t].observations);
    if (release) submap.ReleaseFactor();
    built[t] = std::make_shared<Tile>(cells[t].key, std::move(submap), cells[t].split);
  });
  for (const absl::Status& status : statuses) {
    if (!status.ok()) return status;
  }
  state.index.Restore(std::move(built));
  return absl::OkStatus();
}

absl::StatusOr<map_internal::HeldOutCalibration::State> GetHeldOut(
    Reader* r, std::uint32_t version, const OccupancyMapOptions& options) {
  std::uint32_t count = 0;
  if (!r->Get(&count)) return absl::DataLossError("snapshot held-out records are truncated");
  if (count > static_cast<std::uint32_t>(options.held_out_calibration.capacity)) {
    return absl::DataLossError(
        "snapshot holds more held-out records than held_out_calibration.capacity");
  }
  map_internal::HeldOutCalibration::State state;
  state.records.resize(count);
  for (map_internal::HeldOutRecord& record : state.records) {
    std::uint8_t occupied = 0;
    if (!r->Get(&record.mean) || !r->Get(&record.variance) || !r->Get(&record.weight) ||
        !r->Get(&occupied)) {
      return absl::DataLossError("snapshot held-out records are truncated");
    }
    if (!std::isfinite(record.mean) || !(record.variance >= 0.0) || !(record.weight > 0.0) ||
        !std::isfinite(record.weight) || occupied > 1) {
      return absl::DataLossError("snapshot held-out record is not a prediction");
    }
    record.occupied = occupied == 1;
    if (version >= 7 &&
        (!r->Get(&record.evidence) || !(record.evidence >= 0.0) || !(record.evidence <= 1.0))) {
      return absl::DataLossError("snapshot held-out record's evidence is not a probability");
    }
  }
  return state;
}

// The snapshot's frame around a payload: magic, version, size, payload, checksum.
absl::StatusOr<std::pair<std::uint32_t, std::string_view>> Unframe(std::string_view bytes) {
  if (bytes.size() < sizeof(kMagic) + 16 ||
      std::memcmp(bytes.data(), kMagic, sizeof(kMagic)) != 0) {
    return absl::DataLossError("not a gpmap snapshot (bad magic or too short)");
  }
  Reader header(bytes.substr(sizeof(kMagic)));
  std::uint32_t version;
  std::uint64_t size;
  header.Get(&version);
  if (version < 1 || version > kVersion) {
    return absl::UnimplementedError("snapshot version " + std::to_string(version) +
                                    " is not supported (this build reads versions 1 to " +
                                    std::to_string(kVersion) + ")");
  }
  header.Get(&size);
  const size_t offset = sizeof(kMagic) + 12;
  if (bytes.size() != offset + size + 4) {
    return absl::DataLossError("snapshot is truncated or has trailing bytes");
  }
  const std::string_view payload = bytes.substr(offset, size);
  std::uint32_t stored;
  std::memcpy(&stored, bytes.data() + offset + size, 4);
  if (stored != Checksum(payload)) return absl::DataLossError("snapshot checksum mismatch");
  return std::pair{version, payload};
}

}  // namespace

std::string OccupancyMap::SerializeSnapshot() const {
  const MapState& state = *state_;
  Writer payload;
  PutOptions(state.options, &payload);
  PutModel(*state.index.model(), &payload);
  for (std::int64_t v : state.counters.Load()) payload.Put(v);
  const std::vector<std::shared_ptr<Tile>> cells = state.index.Cells();
  payload.Put<std::uint32_t>(static_cast<std::uint32_t>(cells.size()));
  for (const std::shared_ptr<Tile>& tile : cells) {
    absl::ReaderMutexLock lock(&tile->mutex);
    payload.Put<std::int32_t>(tile->key.level);
    payload.Put<std::int32_t>(tile->key.x);
    payload.Put<std::int32_t>(tile->key.y);
    payload.Put<std::uint8_t>(tile->split ? 1 : 0);
    PutObservations(tile->submap.gp().observations(), &payload);
  }
  const TrainingReservoir::State reservoir = state.reservoir.Save();
  payload.Put<std::int64_t>(reservoir.seen);
  payload.Put<std::uint64_t>(reservoir.generator);
  payload.Put<std::uint32_t>(static_cast<std::uint32_t>(reservoir.scans.size()));
  for (const Observations& scan : reservoir.scans) PutObservations(scan, &payload);
  const map_internal::HeldOutCalibration::State held_out = state.held_out.Save();
  payload.Put<std::uint32_t>(static_cast<std::uint32_t>(held_out.records.size()));
  for (const map_internal::HeldOutRecord& record : held_out.records) {
    payload.Put(record.mean);
    payload.Put(record.variance);
    payload.Put(record.weight);
    payload.Put<std::uint8_t>(record.occupied ? 1 : 0);
    payload.Put(record.evidence);
  }
  if (state.class_layer != nullptr) state.class_layer->Serialize(&payload.bytes());
  if (state.evidence != nullptr) state.evidence->Serialize(&payload.bytes());
  Writer out;
  out.bytes().append(kMagic, sizeof(kMagic));
  out.Put(kVersion);
  out.Put<std::uint64_t>(payload.bytes().size());
  out.bytes().append(payload.bytes());
  out.Put(Checksum(payload.bytes()));
  return std::move(out.bytes());
}

absl::StatusOr<std::unique_ptr<OccupancyMap>> OccupancyMap::DeserializeSnapshot(
    std::string_view bytes, const SnapshotLoadOptions& load) {
  absl::StatusOr<std::pair<std::uint32_t, std::string_view>> framed = Unframe(bytes);
  if (!framed.ok()) return framed.status();
  const auto [version, payload] = *framed;
  Reader r(payload);
  OccupancyMapOptions options;
  if (!GetOptions(&r, version, &options))
    return absl::DataLossError("snapshot options are malformed");
  if (load.memory_budget.has_value()) options.memory_budget = *load.memory_budget;
  // A map saved before the evidence layer existed answers as it did: without one.
  if (version < 7) options.evidence.enabled = false;
  absl::StatusOr<std::unique_ptr<OccupancyMap>> map = Create(options);
  if (!map.ok()) return map.status();
  MapState& state = *(*map)->state_;
  MapHyperparameters h;
  if (absl::Status status = GetHyperparameters(&r, version, options.evidence.enabled, &h);
      !status.ok()) {
    return status;
  }
  LengthScaleOffsets fields;
  if (version >= 3) {
    if (absl::Status status = GetFields(&r, options, &fields); !status.ok()) return status;
  }
  {
    absl::MutexLock writer(&state.writer_mutex);
    if (absl::Status status = state.ApplyHyperparameters(h, &fields); !status.ok()) return status;
  }
  std::array<std::int64_t, MapCounters::kCount> counters;
  for (std::int64_t& c : counters) {
    if (!r.Get(&c)) return absl::DataLossError("snapshot counters are truncated");
  }
  state.counters.Store(counters);
  absl::StatusOr<std::vector<StoredCell>> cells = GetCells(&r, options);
  if (!cells.ok()) return cells.status();
  absl::StatusOr<TrainingReservoir::State> reservoir = GetReservoir(&r, options);
  if (!reservoir.ok()) return reservoir.status();
  state.reservoir.Restore(*std::move(reservoir));
  if (version >= 5) {
    absl::StatusOr<map_internal::HeldOutCalibration::State> held_out =
        GetHeldOut(&r, version, options);
    if (!held_out.ok()) return held_out.status();
    state.held_out.Restore(*std::move(held_out));
  }
  if (state.class_layer != nullptr) {
    std::string_view rest = r.rest();
    if (absl::Status status = state.class_layer->Deserialize(&rest); !status.ok()) return status;
    r.Skip(r.remaining() - rest.size());
  }
  if (state.evidence != nullptr) {
    std::string_view rest = r.rest();
    if (absl::Status status = state.evidence->Deserialize(&rest); !status.ok()) return status;
    r.Skip(r.remaining() - rest.size());
  }
  if (!r.done()) return absl::DataLossError("snapshot has unread bytes");
  if (absl::Status status = RestoreCells(state, *std::move(cells)); !status.ok()) return status;
  return map;
}

absl::Status OccupancyMap::SaveSnapshot(const std::string& path) const {
  return WriteFileDurably(path, SerializeSnapshot());
}

absl::StatusOr<std::unique_ptr<OccupancyMap>> OccupancyMap::LoadSnapshot(
    const std::string& path, const SnapshotLoadOptions& load) {
  absl::StatusOr<std::string> bytes = ReadWholeFile(path);
  if (!bytes.ok()) return bytes.status();
  absl::StatusOr<std::unique_ptr<OccupancyMap>> map = DeserializeSnapshot(*bytes, load);
  if (!map.ok()) {
    return absl::Status(map.status().code(), path + ": " + std::string(map.status().message()));
  }
  return map;
}

}  // namespace gpmap
