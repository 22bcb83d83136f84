// Arena: the storage a graph binds once. Buffers never move and are never freed before the arena,
// so pointers handed out stay valid for the graph's life and a steady-state step allocates nothing.
// Memory is zero-filled when reserved: on machines where touching a fresh page is expensive, the
// cost is paid while the graph is built, not inside the first training steps.
#pragma once

#include <algorithm>
#include <cstddef>
#include <cstring>
#include <memory>
#include <new>
#include <vector>

namespace odm {

class Arena {
 public:
  static constexpr std::size_t kAlignment = 64;  // one cache line; a full AVX-512 register

  explicit Arena(std::size_t chunk_bytes = std::size_t{1} << 20) : chunk_bytes_(chunk_bytes) {}
  Arena(const Arena&) = delete;
  Arena& operator=(const Arena&) = delete;
  Arena(Arena&&) noexcept = default;
  Arena& operator=(Arena&&) noexcept = default;

  // Zero-filled storage for `count` objects of trivially copyable type T, aligned to 64 bytes.
  template <class T>
  T* allocate(std::size_t count) {
    static_assert(alignof(T) <= kAlignment);
    const std::size_t bytes = round_up(std::max<std::size_t>(count, 1) * sizeof(T));
    if (chunks_.empty() || used_ + bytes > chunks_.back().size) {
      const std::size_t size = std::max(bytes, chunk_bytes_);
      chunks_.push_back(Chunk{Buffer(static_cast<std::byte*>(
                                         ::operator new(size, std::align_val_t{kAlignment}))),
                              size});
      std::memset(chunks_.back().data.get(), 0, size);
      used_ = 0;
      reserved_ += size;
    }
    std::byte* p = chunks_.back().data.get() + used_;
    used_ += bytes;
    return reinterpret_cast<T*>(p);
  }

  std::size_t bytes_reserved() const { return reserved_; }

 private:
  struct AlignedDelete {
    void operator()(std::byte* p) const { ::operator delete(p, std::align_val_t{kAlignment}); }
  };
  using Buffer = std::unique_ptr<std::byte, AlignedDelete>;
  struct Chunk {
    Buffer data;
    std::size_t size;
  };
  static std::size_t round_up(std::size_t n) { return (n + kAlignment - 1) / kAlignment * kAlignment; }

  std::vector<Chunk> chunks_;
  std::size_t chunk_bytes_;
  std::size_t used_ = 0;
  std::size_t reserved_ = 0;
};

}  // namespace odm
