// Internal to the map module: appending and reading plain values as raw bytes (host order, as
// the snapshot's doubles and integers are), for the layers that serialise themselves into a map
// snapshot (class_layer.cc, evidence_layer.cc).
//
// Thread-safety: free functions on the caller's buffers.
#ifndef GPMAP_MAP_BYTE_IO_H_
#define GPMAP_MAP_BYTE_IO_H_

#include <cstring>
#include <string>
#include <string_view>

namespace gpmap::map_internal {

template <typename T>
void PutBytes(std::string* out, T value) {
  out->append(reinterpret_cast<const char*>(&value), sizeof value);
}

// False, with `in` unchanged, if fewer than sizeof(T) bytes are left.
template <typename T>
bool TakeBytes(std::string_view* in, T* value) {
  if (in->size() < sizeof(T)) return false;
  std::memcpy(value, in->data(), sizeof(T));
  in->remove_prefix(sizeof(T));
  return true;
}

}  // namespace gpmap::map_internal

#endif  // GPMAP_MAP_BYTE_IO_H_
