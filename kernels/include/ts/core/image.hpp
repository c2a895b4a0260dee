// Image views over caller-owned memory and an owning, SIMD-padded image.
//
// Layout contract (every kernel states which parts of it it relies on):
//  - pixels are interleaved: a row holds width * channels elements of T;
//  - rows are stride_bytes apart; stride_bytes >= width * channels * sizeof(T) and is a multiple of
//    sizeof(T);
//  - a view never owns its memory; its lifetime is bounded by the buffer it points into.
// Image<T> (the owning type) guarantees more, so kernels may use full vectors without tail code:
//  - the first pixel and every row start are aligned to kImageAlignment bytes;
//  - every row is followed by at least kImageRowPaddingBytes readable/writable padding bytes
//    (stride_bytes >= width * channels * sizeof(T) + kImageRowPaddingBytes), so a kernel may load
//    or store one full 64-byte vector past the last pixel of a row. Padding content is unspecified;
//    kernels never let it influence a result.
#pragma once

#include <cassert>
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <memory>
#include <new>
#include <span>
#include <stdexcept>
#include <string>
#include <type_traits>

namespace ts {

/// Alignment of Image<T> rows, in bytes: one AVX-512 vector.
inline constexpr std::size_t kImageAlignment = 64;
/// Bytes each Image<T> row is guaranteed to have past its last element.
inline constexpr std::size_t kImageRowPaddingBytes = 64;

/// A 2-D view of interleaved pixels (T = element type; `const T` for a read-only view).
template <typename T>
class ImageView {
 public:
  using element_type = T;
  using byte_type = std::conditional_t<std::is_const_v<T>, const std::byte, std::byte>;

  constexpr ImageView() noexcept = default;
  /// `data` points at pixel (0, 0); `stride_bytes` is the distance between row starts.
  /// Throws std::invalid_argument if the geometry is inconsistent (negative sizes, a stride shorter
  /// than a row or not a multiple of sizeof(T), null data with a non-empty size).
  ImageView(T* data, int width, int height, std::ptrdiff_t stride_bytes, int channels = 1)
      : data_(data), width_(width), height_(height), channels_(channels), stride_bytes_(stride_bytes) {
    if (width < 0 || height < 0 || channels < 1) {
      throw std::invalid_argument("ImageView: width/height must be >= 0 and channels >= 1 (got " +
                                  std::to_string(width) + "x" + std::to_string(height) + "x" +
                                  std::to_string(channels) + ")");
    }
    const auto row_bytes = static_cast<std::ptrdiff_t>(width) * channels * static_cast<std::ptrdiff_t>(sizeof(T));
    if (height > 0 && stride_bytes < row_bytes) {
      throw std::invalid_argument("ImageView: stride_bytes " + std::to_string(stride_bytes) +
                                  " is shorter than a row (" + std::to_string(row_bytes) + " bytes)");
    }
    if (stride_bytes % static_cast<std::ptrdiff_t>(sizeof(T)) != 0) {
      throw std::invalid_argument("ImageView: stride_bytes " + std::to_string(stride_bytes) +
                                  " is not a multiple of the element size " + std::to_string(sizeof(T)));
    }
    if (data == nullptr && width > 0 && height > 0) {
      throw std::invalid_argument("ImageView: null data for a non-empty image");
    }
  }

  /// A read-only view converts implicitly from a mutable one.
  template <typename U, typename = std::enable_if_t<std::is_same_v<const U, T> && !std::is_same_v<U, T>>>
  constexpr ImageView(const ImageView<U>& other) noexcept  // NOLINT(google-explicit-constructor)
      : data_(other.data()),
        width_(other.width()),
        height_(other.height()),
        channels_(other.channels()),
        stride_bytes_(other.stride_bytes()) {}

  /// Builds a view without validation, for callers that validated the geometry already.
  [[nodiscard]] static constexpr ImageView unchecked(T* data, int width, int height, std::ptrdiff_t stride_bytes,
                                                     int channels = 1) noexcept {
    ImageView v;
    v.data_ = data;
    v.width_ = width;
    v.height_ = height;
    v.channels_ = channels;
    v.stride_bytes_ = stride_bytes;
    return v;
  }

  [[nodiscard]] constexpr T* data() const noexcept { return data_; }
  [[nodiscard]] constexpr int width() const noexcept { return width_; }
  [[nodiscard]] constexpr int height() const noexcept { return height_; }
  [[nodiscard]] constexpr int channels() const noexcept { return channels_; }
  [[nodiscard]] constexpr std::ptrdiff_t stride_bytes() const noexcept { return stride_bytes_; }
  /// Elements (not pixels) between row starts.
  [[nodiscard]] constexpr std::ptrdiff_t stride_elements() const noexcept {
    return stride_bytes_ / static_cast<std::ptrdiff_t>(sizeof(T));
  }
  /// Elements of image data in one row (width * channels).
  [[nodiscard]] constexpr int row_elements() const noexcept { return width_ * channels_; }
  [[nodiscard]] constexpr bool empty() const noexcept { return width_ == 0 || height_ == 0; }

  /// Pointer to the first element of row y. Precondition: 0 <= y < height.
  [[nodiscard]] T* row(int y) const noexcept {
    assert(y >= 0 && y < height_);
    return reinterpret_cast<T*>(reinterpret_cast<byte_type*>(data_) + static_cast<std::ptrdiff_t>(y) * stride_bytes_);
  }
  /// Element c of pixel (x, y). Preconditions: inside the image, 0 <= c < channels.
  [[nodiscard]] T& at(int x, int y, int c = 0) const noexcept {
    assert(x >= 0 && x < width_ && c >= 0 && c < channels_);
    return row(y)[static_cast<std::ptrdiff_t>(x) * channels_ + c];
  }
  /// The row's image elements as a span (padding excluded).
  [[nodiscard]] std::span<T> row_span(int y) const noexcept {
    return {row(y), static_cast<std::size_t>(row_elements())};
  }

  /// The sub-rectangle [x, x + w) x [y, y + h), sharing memory and stride.
  /// Throws std::out_of_range if the rectangle leaves the image.
  [[nodiscard]] ImageView sub(int x, int y, int w, int h) const {
    if (x < 0 || y < 0 || w < 0 || h < 0 || x + w > width_ || y + h > height_) {
      throw std::out_of_range("ImageView::sub: rectangle (" + std::to_string(x) + ", " + std::to_string(y) + ", " +
                              std::to_string(w) + "x" + std::to_string(h) + ") leaves the " + std::to_string(width_) +
                              "x" + std::to_string(height_) + " image");
    }
    if (w == 0 || h == 0) {
      return ImageView(data_, w, h, stride_bytes_, channels_);
    }
    return ImageView(&at(x, y), w, h, stride_bytes_, channels_);
  }

  /// True when both views have the same width, height and channel count.
  template <typename U>
  [[nodiscard]] constexpr bool same_shape(const ImageView<U>& o) const noexcept {
    return width_ == o.width() && height_ == o.height() && channels_ == o.channels();
  }

 private:
  T* data_ = nullptr;
  int width_ = 0;
  int height_ = 0;
  int channels_ = 1;
  std::ptrdiff_t stride_bytes_ = 0;
};

/// Row stride that Image<T> uses for a row of `row_elements` elements of `element_size` bytes:
/// the row plus kImageRowPaddingBytes, rounded up to kImageAlignment.
[[nodiscard]] constexpr std::ptrdiff_t padded_stride_bytes(std::size_t row_elements,
                                                           std::size_t element_size) noexcept {
  const std::size_t bytes = row_elements * element_size + kImageRowPaddingBytes;
  return static_cast<std::ptrdiff_t>((bytes + kImageAlignment - 1) / kImageAlignment * kImageAlignment);
}

/// An owning image with aligned, padded rows (see the contract at the top of this file).
/// Allocates only in its constructor and in reset(); copying is explicit (clone()).
template <typename T>
class Image {
  static_assert(std::is_trivially_copyable_v<T>, "Image<T> holds plain pixel data");

 public:
  Image() = default;
  /// Allocates width x height pixels of `channels` elements, zero-initialised (rows and padding).
  Image(int width, int height, int channels = 1) { reset(width, height, channels); }

  Image(Image&&) noexcept = default;
  Image& operator=(Image&&) noexcept = default;
  Image(const Image&) = delete;
  Image& operator=(const Image&) = delete;

  /// Reallocates for a new geometry (contents zeroed). Throws std::invalid_argument on negative sizes
  /// and std::bad_alloc when memory is exhausted.
  void reset(int width, int height, int channels = 1) {
    if (width < 0 || height < 0 || channels < 1) {
      throw std::invalid_argument("Image: width/height must be >= 0 and channels >= 1 (got " + std::to_string(width) +
                                  "x" + std::to_string(height) + "x" + std::to_string(channels) + ")");
    }
    const auto stride =
        padded_stride_bytes(static_cast<std::size_t>(width) * static_cast<std::size_t>(channels), sizeof(T));
    const std::size_t bytes = static_cast<std::size_t>(stride) * static_cast<std::size_t>(height);
    buffer_.reset();
    if (bytes > 0) {
      void* p = ::operator new (bytes, std::align_val_t{kImageAlignment});
      buffer_.reset(static_cast<std::byte*>(p));
      std::memset(p, 0, bytes);
    }
    width_ = width;
    height_ = height;
    channels_ = channels;
    stride_bytes_ = stride;
  }

  /// A deep copy with the same geometry.
  [[nodiscard]] Image clone() const {
    Image out(width_, height_, channels_);
    if (buffer_) {
      std::memcpy(out.buffer_.get(), buffer_.get(),
                  static_cast<std::size_t>(stride_bytes_) * static_cast<std::size_t>(height_));
    }
    return out;
  }

  [[nodiscard]] ImageView<T> view() noexcept { return make_view<T>(); }
  [[nodiscard]] ImageView<const T> view() const noexcept { return make_view<const T>(); }
  [[nodiscard]] ImageView<const T> cview() const noexcept { return make_view<const T>(); }
  operator ImageView<T>() noexcept { return view(); }               // NOLINT(google-explicit-constructor)
  operator ImageView<const T>() const noexcept { return cview(); }  // NOLINT(google-explicit-constructor)

  [[nodiscard]] T* data() noexcept { return reinterpret_cast<T*>(buffer_.get()); }
  [[nodiscard]] const T* data() const noexcept { return reinterpret_cast<const T*>(buffer_.get()); }
  [[nodiscard]] int width() const noexcept { return width_; }
  [[nodiscard]] int height() const noexcept { return height_; }
  [[nodiscard]] int channels() const noexcept { return channels_; }
  [[nodiscard]] std::ptrdiff_t stride_bytes() const noexcept { return stride_bytes_; }
  [[nodiscard]] bool empty() const noexcept { return width_ == 0 || height_ == 0; }
  [[nodiscard]] T* row(int y) noexcept { return view().row(y); }
  [[nodiscard]] const T* row(int y) const noexcept { return cview().row(y); }
  [[nodiscard]] T& at(int x, int y, int c = 0) noexcept { return view().at(x, y, c); }
  [[nodiscard]] const T& at(int x, int y, int c = 0) const noexcept { return cview().at(x, y, c); }

 private:
  struct AlignedDelete {
    void operator()(std::byte* p) const noexcept { ::operator delete (p, std::align_val_t{kImageAlignment}); }
  };

  template <typename U>
  [[nodiscard]] ImageView<U> make_view() const noexcept {
    // The geometry was validated in reset(); build the view without re-checking.
    return ImageView<U>::unchecked(reinterpret_cast<U*>(buffer_.get()), width_, height_, stride_bytes_, channels_);
  }

  std::unique_ptr<std::byte, AlignedDelete> buffer_;
  int width_ = 0;
  int height_ = 0;
  int channels_ = 1;
  std::ptrdiff_t stride_bytes_ = 0;
};

}  // namespace ts
