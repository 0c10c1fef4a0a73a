//! The page, compiled into the binary: plain HTML, CSS and JavaScript with no build step and no
//! external resources, so `homer prompt` works offline and the page always matches the server.

pub const INDEX_HTML: &str = include_str!("assets/index.html");
pub const APP_JS: &str = include_str!("assets/app.js");
pub const APP_CSS: &str = include_str!("assets/app.css");

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_page_loads_nothing_from_elsewhere() {
        for text in [INDEX_HTML, APP_JS, APP_CSS] {
            assert!(!text.contains("http://") && !text.contains("https://"));
            assert!(!text.contains("//cdn"));
        }
        assert!(INDEX_HTML.contains("/app.js") && INDEX_HTML.contains("/app.css"));
    }
}
