#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>

namespace semedge::submap {

// An adaptive binary range coder (the kind LZMA uses: a 32-bit range, 11-bit probabilities that
// move 1/32 of the way towards each coded bit) and, on top of it, an adaptive code for integers.
// Format version 3 of the submap codes its keyframes, contours and landmark positions with it
// (streams.h; proto/semedge/v1/submap.proto gives the bit stream).
//
//   RangeEncoder encoder;
//   IntegerModel model;
//   model.Encode(-17, &encoder);
//   const std::string bytes = encoder.Finish();
//   RangeDecoder decoder(bytes);
//   const int64_t value = model.Decode(&decoder);  // -17, with a fresh model
//   decoder.Done();                                 // true: every byte read, none missing

// Probability that the next bit is 0, in units of 2^-11; starts at one half.
class BitModel {
 public:
  static constexpr int kBits = 11;
  static constexpr uint32_t kOne = 1u << kBits;
  // How fast the probability follows the bits: it moves 2^-kAdaptShift of the way per bit.
  static constexpr int kAdaptShift = 5;

  uint32_t probability_of_zero() const { return probability_; }
  void Update(int bit) {
    if (bit == 0) {
      probability_ += (kOne - probability_) >> kAdaptShift;
    } else {
      probability_ -= probability_ >> kAdaptShift;
    }
  }

 private:
  uint32_t probability_ = kOne / 2;
};

class RangeEncoder {
 public:
  void EncodeBit(int bit, BitModel* model);
  // The low `count` bits of `value` (count <= 32), most significant first, each at 1/2.
  void EncodeDirect(uint32_t value, int count);
  // Flushes and returns the coded bytes; the encoder is spent afterwards.
  std::string Finish();

 private:
  void Normalize();
  void ShiftLow();

  uint64_t low_ = 0;
  uint32_t range_ = 0xFFFFFFFFu;
  uint8_t cache_ = 0;
  uint64_t cache_size_ = 1;
  std::string bytes_;
};

// Decodes what a RangeEncoder wrote. Reading past the end yields zero bits and counts as a
// truncated stream; a first byte other than 0, or a code outside the range, as a corrupt one
// (no encoder writes either). Done() is false after both, so that no input can make the
// decoder fail other than by these flags.
class RangeDecoder {
 public:
  explicit RangeDecoder(std::string_view bytes);

  int DecodeBit(BitModel* model);
  uint32_t DecodeDirect(int count);

  // True when the stream was read exactly to its end: nothing missing, nothing left over.
  bool Done() const { return position_ == bytes_.size() && missing_ == 0 && !corrupt_; }
  // True when the decoder has had to read past the end (the stream is cut short).
  bool truncated() const { return missing_ > 0; }
  // True when the bytes are no encoder's.
  bool corrupt() const { return corrupt_; }

 private:
  uint8_t NextByte();
  void Normalize();

  std::string_view bytes_;
  size_t position_ = 0;
  size_t missing_ = 0;
  bool corrupt_ = false;
  uint32_t range_ = 0xFFFFFFFFu;
  uint32_t code_ = 0;
};

// An adaptive code for signed integers in [-(2^32 - 1), 2^32 - 1]: the bit length of the
// magnitude (0 for zero) in unary, each position with its own probability; the sign; then the
// bits below the leading one, the first kModelledBits of them adaptive (in the context of the
// bit length and the bits before), the rest at 1/2. Small values that recur cost a bit or two;
// none costs more than about 250 bits (an adaptive bit at most 6). Keep one model per kind of
// value, so that each learns its own distribution. Encode() takes values in the range only
// (kMaxMagnitude): beyond it, it codes the low 32 bits of the magnitude, never out of bounds.
class IntegerModel {
 public:
  static constexpr int kMaxBitLength = 32;
  static constexpr int64_t kMaxMagnitude = (int64_t{1} << kMaxBitLength) - 1;
  static constexpr int kModelledBits = 2;

  void Encode(int64_t value, RangeEncoder* encoder);
  int64_t Decode(RangeDecoder* decoder);

 private:
  // Context of a modelled mantissa bit: bit length, and the bits already coded below the
  // leading one (a leading 1 marks where they start).
  static int MantissaContext(int bit_length, uint32_t prefix) {
    return bit_length * (1 << kModelledBits) + static_cast<int>(prefix);
  }

  std::array<BitModel, kMaxBitLength + 1> length_;
  BitModel sign_;
  std::array<BitModel, (kMaxBitLength + 1) * (1 << kModelledBits)> mantissa_;
};

}  // namespace semedge::submap
