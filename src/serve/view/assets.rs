//! The viewer page, compiled into the binary: HTML, CSS and one ES module with no build step. It
//! imports three.js and Spark through an import map that points at this server's `/vendor/`
//! (the npm packages in the set-up cache), so nothing comes from the network.

pub const VIEW_HTML: &str = include_str!("assets/view.html");
pub const VIEW_JS: &str = include_str!("assets/view.js");
pub const VIEW_CSS: &str = include_str!("assets/view.css");

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_page_loads_nothing_from_elsewhere() {
        for text in [VIEW_HTML, VIEW_JS, VIEW_CSS] {
            assert!(!text.contains("http://") && !text.contains("https://"));
            assert!(!text.contains("//cdn"));
        }
        assert!(VIEW_HTML.contains("/vendor/three/") && VIEW_HTML.contains("/vendor/spark/"));
        assert!(VIEW_HTML.contains("/view.js") && VIEW_HTML.contains("/view.css"));
    }
}
