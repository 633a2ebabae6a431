// tests/core/glb_test_reader.h — a small GLB reader for tests of the animation writer
// (smiled/gltf_write.h), written from the glTF 2.0 specification and independent of core's
// writer and reader: the container's chunks, the JSON document, and plain (not compressed,
// not sparse) float SCALAR accessors, which is what glTF animation samplers hold. Anything
// else, or a length that does not fit, throws std::runtime_error.
#ifndef SMILED_TESTS_CORE_GLB_TEST_READER_H_
#define SMILED_TESTS_CORE_GLB_TEST_READER_H_

#include <cstdint>
#include <cstring>
#include <span>
#include <stdexcept>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

namespace smiled::test {

struct TestGlb {
  nlohmann::json doc;
  std::vector<std::uint8_t> bin;  // the BIN chunk (empty when absent)
  std::uint32_t json_chunk_length = 0;
  std::uint32_t bin_chunk_length = 0;
  std::uint32_t total_length = 0;
};

inline std::uint32_t TestU32(const std::uint8_t* p) {
  std::uint32_t v;
  std::memcpy(&v, p, 4);
  return v;
}

inline TestGlb ReadTestGlb(std::span<const std::uint8_t> b) {
  auto fail = [](const char* what) { throw std::runtime_error(what); };
  if (b.size() < 20 || TestU32(b.data()) != 0x46546C67u) fail("no glTF header");
  if (TestU32(b.data() + 4) != 2) fail("not version 2");
  TestGlb g;
  g.total_length = TestU32(b.data() + 8);
  if (g.total_length != b.size()) fail("header length differs from the size");
  std::size_t at = 12;
  bool first = true;
  while (at < b.size()) {
    if (b.size() - at < 8) fail("truncated chunk header");
    const std::uint32_t len = TestU32(b.data() + at);
    const std::uint32_t type = TestU32(b.data() + at + 4);
    if (len % 4 != 0) fail("chunk length not a multiple of 4");
    if (len > b.size() - at - 8) fail("truncated chunk");
    const std::uint8_t* d = b.data() + at + 8;
    if (first) {
      if (type != 0x4E4F534Au) fail("first chunk is not JSON");
      g.doc = nlohmann::json::parse(d, d + len);
      g.json_chunk_length = len;
      first = false;
    } else if (type == 0x004E4942u && g.bin.empty()) {
      g.bin.assign(d, d + len);
      g.bin_chunk_length = len;
    }
    at += 8 + len;
  }
  if (first) fail("no JSON chunk");
  return g;
}

// accessors[index] as floats: componentType FLOAT, type SCALAR, buffer 0 (the BIN chunk).
inline std::vector<float> ReadTestFloats(const TestGlb& g, std::size_t index) {
  const nlohmann::json& a = g.doc.at("accessors").at(index);
  if (a.at("componentType").get<int>() != 5126 || a.at("type") != "SCALAR") {
    throw std::runtime_error("not a float SCALAR accessor");
  }
  if (a.contains("sparse")) throw std::runtime_error("sparse accessor");
  const nlohmann::json& v = g.doc.at("bufferViews").at(a.at("bufferView").get<std::size_t>());
  if (v.at("buffer").get<int>() != 0 || v.contains("extensions")) {
    throw std::runtime_error("not a plain view of the BIN chunk");
  }
  const std::size_t stride = v.value("byteStride", std::size_t{4});
  const std::size_t start = v.value("byteOffset", std::size_t{0}) + a.value("byteOffset", 0u);
  const std::size_t count = a.at("count").get<std::size_t>();
  const std::size_t view_end =
      v.value("byteOffset", std::size_t{0}) + v.at("byteLength").get<std::size_t>();
  if (start % 4 != 0) throw std::runtime_error("float data not 4-byte aligned");
  if (count == 0 || start + (count - 1) * stride + 4 > view_end || view_end > g.bin.size()) {
    throw std::runtime_error("accessor outside its view or buffer");
  }
  std::vector<float> out(count);
  for (std::size_t i = 0; i < count; ++i) std::memcpy(&out[i], &g.bin[start + i * stride], 4);
  return out;
}

}  // namespace smiled::test

#endif  // SMILED_TESTS_CORE_GLB_TEST_READER_H_
