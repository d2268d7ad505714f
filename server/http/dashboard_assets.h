// The dashboard's static files, embedded into granqd at build time: CMake runs `npm ci`
// on server/http/dashboard/package-lock.json into the build directory and
// server/http/dashboard/embed_assets.cmake turns the page's own files and the plotting library's
// dist files into byte arrays (a generated dashboard_assets.cc). granqd reads no asset directory.
#pragma once

#include <cstddef>
#include <span>
#include <string_view>

namespace granq::server::dashboard {

struct Asset {
  std::string_view path;  // URL path, e.g. "/" or "/assets/dashboard.js"
  std::string_view mime;  // Content-Type
  std::string_view etag;  // quoted strong validator: a SHA-256 prefix of the bytes
  const unsigned char* data;
  std::size_t size;
};

std::span<const Asset> Assets();
// The asset served at `path`, or nullptr.
const Asset* FindAsset(std::string_view path);

}  // namespace granq::server::dashboard
