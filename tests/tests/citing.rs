//! Issue 29, point 7: the repository says whose method it implements and under which licence.
//! The README and `CITATION.cff` name the paper and its four authors, `LICENSE` is the MIT text
//! the workspace's `license = "MIT"` promises, and no manifest carries a placeholder address.

use std::fs;

use precog_e2e::workspace;

/// The paper's title as the paper spells it, and its authors' family names.
const TITLE: &str = "PRECOC: Predictable Robot Evolves via Control Optimization and GP";
const AUTHORS: [&str; 4] = ["Bertschinger", "Welch", "Bagrow", "Bongard"];

fn read(name: &str) -> String {
    fs::read_to_string(workspace().join(name)).unwrap_or_else(|e| panic!("{name}: {e}"))
}

#[test]
fn the_paper_its_authors_and_the_licence_are_named() {
    let readme = read("README.md");
    let citation = read("CITATION.cff");
    for (name, text) in [("README.md", &readme), ("CITATION.cff", &citation)] {
        assert!(text.contains(TITLE), "{name} does not name the paper");
        for author in AUTHORS {
            assert!(text.contains(author), "{name} does not name {author}");
        }
    }
    assert!(citation.contains("preferred-citation:"), "CITATION.cff");
    assert!(citation.contains("license: MIT"), "CITATION.cff");
    let licence = read("LICENSE");
    assert!(licence.starts_with("MIT License"), "LICENSE is not MIT's");
    assert!(licence.contains("Permission is hereby granted, free of charge"));
    let cargo = read("Cargo.toml");
    assert!(cargo.contains("license = \"MIT\""), "Cargo.toml");
    for text in [&cargo, &citation, &readme] {
        for placeholder in ["example.com", "your-org", "OWNER/", "<repo>"] {
            assert!(!text.contains(placeholder), "a placeholder: {placeholder}");
        }
    }
}
