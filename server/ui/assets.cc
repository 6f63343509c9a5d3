#include "server/ui/assets.h"

#include <algorithm>

namespace safetune::ui {

std::string_view ContentTypeFor(std::string_view name) {
  const auto ends_with = [&](std::string_view ext) {
    return name.size() > ext.size() && name.substr(name.size() - ext.size()) == ext;
  };
  if (ends_with(".html")) return "text/html; charset=utf-8";
  if (ends_with(".css")) return "text/css; charset=utf-8";
  if (ends_with(".js")) return "text/javascript; charset=utf-8";
  if (ends_with(".svg")) return "image/svg+xml";
  return {};
}

const std::vector<Asset>& Assets() {
  static const std::vector<Asset> kAssets = [] {
    std::vector<Asset> out;
    for (const EmbeddedFile& f : EmbeddedFiles()) {
      out.push_back({f.name, ContentTypeFor(f.name), f.body});
    }
    std::sort(out.begin(), out.end(),
              [](const Asset& a, const Asset& b) { return a.name < b.name; });
    return out;
  }();
  return kAssets;
}

const Asset* FindAsset(std::string_view name) {
  const std::vector<Asset>& all = Assets();
  const auto it = std::lower_bound(all.begin(), all.end(), name,
                                   [](const Asset& a, std::string_view n) { return a.name < n; });
  return it != all.end() && it->name == name ? &*it : nullptr;
}

}  // namespace safetune::ui
