#include "common/submap/range_coder.h"

namespace semedge::submap {
namespace {

// The range is renormalized (shifted by a byte) whenever it falls below this.
constexpr uint32_t kTop = 1u << 24;

}  // namespace

void RangeEncoder::EncodeBit(int bit, BitModel* model) {
  const uint32_t bound = (range_ >> BitModel::kBits) * model->probability_of_zero();
  if (bit == 0) {
    range_ = bound;
  } else {
    low_ += bound;
    range_ -= bound;
  }
  model->Update(bit);
  Normalize();
}

void RangeEncoder::EncodeDirect(uint32_t value, int count) {
  for (int i = count - 1; i >= 0; --i) {
    range_ >>= 1;
    if ((value >> i) & 1u) low_ += range_;
    Normalize();
  }
}

void RangeEncoder::Normalize() {
  while (range_ < kTop) {
    range_ <<= 8;
    ShiftLow();
  }
}

// Emits the byte above the 32-bit window once no carry can change it any more: a run of 0xFF
// bytes waits in cache_size_ until the carry (bit 32 of low_) is known.
void RangeEncoder::ShiftLow() {
  if (static_cast<uint32_t>(low_) < 0xFF000000u || (low_ >> 32) != 0) {
    const uint8_t carry = static_cast<uint8_t>(low_ >> 32);
    uint8_t byte = cache_;
    do {
      bytes_.push_back(static_cast<char>(static_cast<uint8_t>(byte + carry)));
      byte = 0xFF;
    } while (--cache_size_ != 0);
    cache_ = static_cast<uint8_t>(low_ >> 24);
  }
  ++cache_size_;
  low_ = (low_ & 0x00FFFFFFu) << 8;
}

std::string RangeEncoder::Finish() {
  for (int i = 0; i < 5; ++i) ShiftLow();
  return std::move(bytes_);
}

RangeDecoder::RangeDecoder(std::string_view bytes) : bytes_(bytes) {
  // The first byte is the encoder's initial cache (always 0), then four of the code.
  if (NextByte() != 0) corrupt_ = true;
  for (int i = 0; i < 4; ++i) code_ = (code_ << 8) | NextByte();
}

uint8_t RangeDecoder::NextByte() {
  if (position_ < bytes_.size()) return static_cast<uint8_t>(bytes_[position_++]);
  ++missing_;
  return 0;
}

void RangeDecoder::Normalize() {
  while (range_ < kTop) {
    range_ <<= 8;
    code_ = (code_ << 8) | NextByte();
  }
}

int RangeDecoder::DecodeBit(BitModel* model) {
  // An encoder keeps the code below the range.
  if (code_ >= range_) corrupt_ = true;
  const uint32_t bound = (range_ >> BitModel::kBits) * model->probability_of_zero();
  int bit;
  if (code_ < bound) {
    range_ = bound;
    bit = 0;
  } else {
    code_ -= bound;
    range_ -= bound;
    bit = 1;
  }
  model->Update(bit);
  Normalize();
  return bit;
}

uint32_t RangeDecoder::DecodeDirect(int count) {
  if (code_ >= range_) corrupt_ = true;
  uint32_t value = 0;
  for (int i = 0; i < count; ++i) {
    range_ >>= 1;
    uint32_t bit = 0;
    if (code_ >= range_) {
      code_ -= range_;
      bit = 1;
    }
    value = (value << 1) | bit;
    Normalize();
  }
  return value;
}

void IntegerModel::Encode(int64_t value, RangeEncoder* encoder) {
  // Unsigned negation: no overflow for any value; out-of-range magnitudes are cut to 32 bits.
  const uint64_t magnitude =
      (value < 0 ? 0 - static_cast<uint64_t>(value) : static_cast<uint64_t>(value)) & uint64_t{kMaxMagnitude};
  const int bit_length = magnitude == 0 ? 0 : 64 - __builtin_clzll(magnitude);
  for (int i = 0; i < bit_length; ++i) encoder->EncodeBit(1, &length_[i]);
  if (bit_length < kMaxBitLength) encoder->EncodeBit(0, &length_[bit_length]);
  if (bit_length == 0) return;
  encoder->EncodeBit(value < 0 ? 1 : 0, &sign_);
  uint32_t prefix = 1;
  for (int i = bit_length - 2; i >= 0; --i) {
    const int bit = static_cast<int>((magnitude >> i) & 1u);
    if (bit_length - 2 - i < kModelledBits) {
      encoder->EncodeBit(bit, &mantissa_[MantissaContext(bit_length, prefix)]);
      prefix = (prefix << 1) | static_cast<uint32_t>(bit);
    } else {
      // The rest at once.
      encoder->EncodeDirect(static_cast<uint32_t>(magnitude), i + 1);
      break;
    }
  }
}

int64_t IntegerModel::Decode(RangeDecoder* decoder) {
  int bit_length = 0;
  while (bit_length < kMaxBitLength && decoder->DecodeBit(&length_[bit_length]) == 1) ++bit_length;
  if (bit_length == 0) return 0;
  const bool negative = decoder->DecodeBit(&sign_) == 1;
  uint64_t magnitude = 1;
  uint32_t prefix = 1;
  for (int i = bit_length - 2; i >= 0; --i) {
    if (bit_length - 2 - i < kModelledBits) {
      const int bit = decoder->DecodeBit(&mantissa_[MantissaContext(bit_length, prefix)]);
      prefix = (prefix << 1) | static_cast<uint32_t>(bit);
      magnitude = (magnitude << 1) | static_cast<uint64_t>(bit);
    } else {
      magnitude = (magnitude << (i + 1)) | decoder->DecodeDirect(i + 1);
      break;
    }
  }
  const int64_t signed_magnitude = static_cast<int64_t>(magnitude);
  return negative ? -signed_magnitude : signed_magnitude;
}

}  // namespace semedge::submap
