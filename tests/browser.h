// A page rendered by headless Chromium (Debian's `chromium`), for the tests
// of the job report: the DOM after load, the console messages the page
// logged (Chromium's --enable-logging prints them as "INFO:CONSOLE" lines),
// and a screenshot.
#ifndef VISFORCE_TESTS_BROWSER_H_
#define VISFORCE_TESTS_BROWSER_H_

#include <string>
#include <vector>

#include "absl/status/statusor.h"

namespace visforce::testing {

struct RenderedPage {
  std::string dom;                    // --dump-dom
  std::vector<std::string> console;   // one line per console message
  std::string screenshot_path;        // PNG, written if asked for
};

// Loads file://`html_path` twice (--dump-dom, then --screenshot into
// `screenshot_path` unless empty), each within 60 s. UNAVAILABLE if
// chromium is not installed (scripts/setup installs it).
absl::StatusOr<RenderedPage> RenderInChromium(const std::string& html_path,
                                              const std::string& screenshot_path);

// Occurrences of `needle` in `text` from `from` up to `to` (npos = the end).
int CountIn(const std::string& text, const std::string& needle, size_t from = 0,
            size_t to = std::string::npos);
// The text of the element that starts with `open_tag_prefix` (e.g.
// `<svg id="fig11a_force"`), up to the first `close_tag` after it; "" if
// absent.
std::string ElementText(const std::string& dom, const std::string& open_tag_prefix,
                        const std::string& close_tag);

}  // namespace visforce::testing

#endif  // VISFORCE_TESTS_BROWSER_H_
