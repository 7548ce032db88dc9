// Internal: a PLY file checked in full before OpenMesh reads it. OpenMesh's PLY reader trusts
// the file: it loops forever on some malformed property lines, crashes on a property before
// the first element, reserves memory for the declared counts before reading a byte of the
// body ("element vertex 400000000" in a 300-byte file asked for 38 GB), and in an ASCII body
// takes a stray token as the next list's length and grows that list without bound (a face
// line "3 0 1 3-3 0 2 3" asked for 2 GB). All found by fuzzing (tests/fuzz/fuzz_template.cpp).
#pragma once

#include <string>

#include "mt/core/error.h"

namespace mt::mesh::detail {

// The longest property list a body may hold (a polygon's vertex count): the face data has
// triangles and quads.
inline constexpr long kMaxPlyListLength = 64;

// Ok, or kCorrupt "<path>:<line>: PLY ...: why" (1-based line) at the first of, in the header:
// a first line other than "ply", a format line other than ascii / binary_little_endian /
// binary_big_endian 1.0, a line other than comment, obj_info, element NAME COUNT, property
// TYPE NAME or property list INTTYPE TYPE NAME (after an element), end_header; a control byte;
// a count the file's size cannot hold. In the body, every declared element is there: in ASCII
// one line per element with one number per scalar property (an integer in its type's range
// for an integer type) and for a list a length in [0, kMaxPlyListLength] followed by exactly
// that many numbers; in binary the bytes each element needs, every list length in that range.
// kIo from reading. Finiteness and the radius bound are the caller's.
Status check_ply(const std::string& path);

}  // namespace mt::mesh::detail
