#pragma once
// Open-addressing hash map from uint64 keys to uint32 values (linear probing,
// backward-shift deletion, no tombstones). The voxel grid does a few hash
// look-ups per inserted point and per neighbour block; std::unordered_map's
// node allocation and pointer chasing cost several times more.
#include <cstdint>
#include <vector>

namespace segmap {

class FlatHashMap {
 public:
  static constexpr uint32_t kMissing = 0xFFFFFFFFu;

  explicit FlatHashMap(size_t initial_capacity = 1024) { rehash(round_up(initial_capacity)); }

  size_t size() const { return size_; }

  uint32_t find(uint64_t key) const {
    size_t i = slot_of(key);
    while (used_[i]) {
      if (keys_[i] == key) return values_[i];
      i = (i + 1) & mask_;
    }
    return kMissing;
  }

  // Inserts (key, value) if the key is absent; returns the stored value.
  uint32_t insert(uint64_t key, uint32_t value) {
    if ((size_ + 1) * 10 > keys_.size() * 7) rehash(keys_.size() * 2);
    size_t i = slot_of(key);
    while (used_[i]) {
      if (keys_[i] == key) return values_[i];
      i = (i + 1) & mask_;
    }
    used_[i] = 1; keys_[i] = key; values_[i] = value; ++size_;
    return value;
  }

  bool erase(uint64_t key) {
    size_t i = slot_of(key);
    while (used_[i] && keys_[i] != key) i = (i + 1) & mask_;
    if (!used_[i]) return false;
    // Backward-shift: pull later entries of the same probe run into the gap.
    size_t gap = i;
    size_t j = (i + 1) & mask_;
    while (used_[j]) {
      const size_t home = slot_of(keys_[j]);
      // Move j into the gap if its home is not strictly between gap and j (cyclically).
      const bool movable = ((j - home) & mask_) >= ((j - gap) & mask_);
      if (movable) {
        keys_[gap] = keys_[j]; values_[gap] = values_[j];
        gap = j;
      }
      j = (j + 1) & mask_;
    }
    used_[gap] = 0;
    --size_;
    return true;
  }

  void clear() {
    std::fill(used_.begin(), used_.end(), 0);
    size_ = 0;
  }

 private:
  static size_t round_up(size_t n) {
    size_t c = 16;
    while (c < n) c <<= 1;
    return c;
  }
  size_t slot_of(uint64_t key) const {
    // splitmix64 finaliser: voxel keys are highly structured.
    key ^= key >> 30; key *= 0xbf58476d1ce4e5b9ULL;
    key ^= key >> 27; key *= 0x94d049bb133111ebULL;
    key ^= key >> 31;
    return static_cast<size_t>(key) & mask_;
  }
  void rehash(size_t capacity) {
    std::vector<uint64_t> old_keys; old_keys.swap(keys_);
    std::vector<uint32_t> old_values; old_values.swap(values_);
    std::vector<uint8_t> old_used; old_used.swap(used_);
    keys_.assign(capacity, 0); values_.assign(capacity, 0); used_.assign(capacity, 0);
    mask_ = capacity - 1; size_ = 0;
    for (size_t i = 0; i < old_keys.size(); ++i)
      if (old_used[i]) insert(old_keys[i], old_values[i]);
  }

  std::vector<uint64_t> keys_;
  std::vector<uint32_t> values_;
  std::vector<uint8_t> used_;
  size_t mask_ = 0;
  size_t size_ = 0;
};

}  // namespace segmap
