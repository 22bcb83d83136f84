// safetensors files (the format PyTorch users open with `safetensors.torch.load_file`):
//
//   u64 little-endian N | N bytes of JSON header, space-padded | raw little-endian buffer
//
// The header maps each tensor name to {dtype, shape, data_offsets: [begin, end)} within the
// buffer, plus an optional "__metadata__" object of strings. The writer pads the header so the
// buffer starts 8-byte aligned and replaces the target atomically (temporary file, fsync,
// rename, fsync of the directory), so a crash leaves the old file or the new one, never half.
//
// The reader trusts nothing: header length capped at 100,000,000 bytes and within the file,
// strict JSON, known dtypes, integer shapes (at most 64 dimensions) and offsets with overflow
// checks, numel x dtype size equal to the byte range, ranges contiguous from 0 with no holes or
// overlaps, the last one ending at the end of the file, no duplicate names. It allocates the file's size plus an index of the
// header (a small multiple of the header, itself within the file), never what a length field
// claims. Every problem throws CheckpointError naming the file and what is wrong.
//
// The format's shared parts are in safetensors_format.hpp, the writer in safetensors_writer.hpp,
// the reader (SafetensorsFile) in safetensors_reader.hpp; this header brings all three.
#pragma once

#include "odm/io/safetensors_format.hpp"
#include "odm/io/safetensors_reader.hpp"
#include "odm/io/safetensors_writer.hpp"
