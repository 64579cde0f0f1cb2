//! The style of a data series (colour, dash pattern and marker) and a study's [`Palette`],
//! which gives each of the study's variants one style for all of its figures: a reader who
//! learns that a variant is the red dashed line with triangles in one figure finds it so in
//! every other, whichever variants that figure shows beside it.

/// A line's dash pattern.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Dash {
    Solid,
    Dashed,
    Dotted,
    LongDashed,
}

/// The marker drawn along a line and in its legend entry.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Marker {
    Circle,
    Triangle,
    Cross,
    /// A filled circle.
    Disc,
}

/// How one data series is drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Style {
    /// Red, green and blue.
    pub colour: [u8; 3],
    pub dash: Dash,
    pub marker: Marker,
}

const COLOURS: [[u8; 3]; 6] = [
    [31, 119, 180],
    [214, 39, 40],
    [44, 160, 44],
    [255, 127, 14],
    [148, 103, 189],
    [90, 90, 90],
];
const DASHES: [Dash; 4] = [Dash::Solid, Dash::Dashed, Dash::Dotted, Dash::LongDashed];
const MARKERS: [Marker; 4] = [
    Marker::Circle,
    Marker::Triangle,
    Marker::Cross,
    Marker::Disc,
];

impl Style {
    /// The `i`-th style. Colour, dash and marker cycle with different periods (6, 4 and 8,
    /// the marker advancing by one and a half per step), so that neighbouring styles differ
    /// in all three and the first 24 are all distinct.
    pub fn nth(i: usize) -> Self {
        Self {
            colour: COLOURS[i % COLOURS.len()],
            dash: DASHES[i % DASHES.len()],
            marker: MARKERS[(i / 2 + i) % MARKERS.len()],
        }
    }

    /// The colour as SVG writes it, `#RRGGBB`.
    pub fn svg_colour(&self) -> String {
        let [r, g, b] = self.colour;
        format!("#{r:02X}{g:02X}{b:02X}")
    }
}

/// The styles of a study's variants, assigned once from the study's list of them: the
/// `i`-th name takes [`Style::nth`]`(i)` in every figure that shows it.
#[derive(Debug, Clone, Default)]
pub struct Palette {
    names: Vec<String>,
}

impl Palette {
    pub fn new<S: Into<String>>(names: impl IntoIterator<Item = S>) -> Self {
        Self {
            names: names.into_iter().map(Into::into).collect(),
        }
    }

    /// The style of `name`; none for a name the study does not list.
    pub fn style(&self, name: &str) -> Option<Style> {
        self.names.iter().position(|n| n == name).map(Style::nth)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_first_styles_are_distinct_and_neighbours_differ_in_everything() {
        let all: std::collections::HashSet<Style> = (0..24).map(Style::nth).collect();
        assert_eq!(all.len(), 24);
        for i in 0..24 {
            let (a, b) = (Style::nth(i), Style::nth(i + 1));
            assert!(a.colour != b.colour && a.dash != b.dash && a.marker != b.marker);
        }
        assert_eq!(Style::nth(0).svg_colour(), "#1F77B4");
    }

    #[test]
    fn a_palette_styles_a_name_by_its_place_in_the_study() {
        let p = Palette::new(["a", "b", "c"]);
        assert_eq!(p.style("c"), Some(Style::nth(2)));
        assert_eq!(p.style("a"), Some(Style::nth(0)));
        assert_eq!(p.style("d"), None);
    }
}
