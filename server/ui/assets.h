// The clinician's web console: static files (server/ui/assets/*) embedded into the binary at
// build time by cmake/embed_ui_assets.cmake, as migrations are. Nothing is read from disk or
// downloaded at run time, and there is no front-end build step: the assets are plain ES modules,
// CSS and SVG, served as written.
//
//   const Asset* a = FindAsset("app.js");   // null: no such asset
//   if (a) respond(200, a->content_type, a->body);
#pragma once

#include <string_view>
#include <vector>

namespace safetune::ui {

// One embedded file as the generator writes it: its name in server/ui/assets/ and its bytes.
struct EmbeddedFile {
  std::string_view name;
  std::string_view body;
};

// Every file of server/ui/assets/, sorted by name (generated).
const std::vector<EmbeddedFile>& EmbeddedFiles();

struct Asset {
  std::string_view name;
  std::string_view content_type;  // with "; charset=utf-8" for text
  std::string_view body;
};

// The content type an asset name is served with, by extension (.html, .css, .js, .svg); empty
// for any other name (such a file is never embedded: the generator refuses it).
std::string_view ContentTypeFor(std::string_view name);

// The asset called `name` (one path segment, e.g. "index.html"); null when there is none.
const Asset* FindAsset(std::string_view name);

// Every asset, sorted by name.
const std::vector<Asset>& Assets();

}  // namespace safetune::ui
