//! The figures' colours and sizes, in one place so that every figure draws a controller the
//! same way and the tests can look for a trace by its colour.

use plotters::style::RGBColor;

use crate::control::ControllerKind;

/// The constraint line `x1 = x_max` (and the x_max step line when it was edited live).
pub const X_MAX: RGBColor = RGBColor(0xD6, 0x27, 0x28);
/// Markers where the plotted x1 is above x_max.
pub const CROSSING: RGBColor = RGBColor(0x7F, 0x00, 0x00);
/// The input bounds `u_min`, `u_max` and other reference lines.
pub const BOUND: RGBColor = RGBColor(0x7F, 0x7F, 0x7F);
/// Event ticks.
pub const EVENT: RGBColor = RGBColor(0x44, 0x44, 0x44);
/// Spans where the loop was not armed (disarmed), and where it was stopped (e-stop, watchdog).
pub const DISARMED: RGBColor = RGBColor(0xC8, 0xC8, 0xC8);
/// Spans where the loop was stopped by the e-stop or the watchdog (light red).
pub const STOPPED: RGBColor = RGBColor(0xF4, 0xB6, 0xB6);

/// The colour of a controller's traces (the Tableau palette; the two of the paper's Fig. 7,
/// nominal and robust CBF-CLF-QP, are orange and blue).
pub fn controller(kind: ControllerKind) -> RGBColor {
    match kind {
        ControllerKind::RobustCbfClfQp => RGBColor(0x1F, 0x77, 0xB4),
        ControllerKind::CbfClfQp => RGBColor(0xFF, 0x7F, 0x0E),
        ControllerKind::ClfQp => RGBColor(0x2C, 0xA0, 0x2C),
        ControllerKind::ClfQpConstrained => RGBColor(0x94, 0x67, 0xBD),
        ControllerKind::CbfClfQpConstrained => RGBColor(0x8C, 0x56, 0x4B),
        ControllerKind::RobustClfQp => RGBColor(0xE3, 0x77, 0xC2),
        ControllerKind::RobustCbfClfQpRobustConstraints => RGBColor(0x17, 0xBE, 0xCF),
    }
}

/// `#RRGGBB`, as the SVG backend writes a stroke.
pub fn hex(c: RGBColor) -> String {
    format!("#{:02X}{:02X}{:02X}", c.0, c.1, c.2)
}

/// Font family the figures use (registered with the bundled font, see `output`).
pub const FONT: &str = "sans-serif";
/// Font size of a figure's title \[px\].
pub const TITLE_PX: u32 = 18;
/// Font size of panel captions and axis descriptions \[px\].
pub const LABEL_PX: u32 = 14;
/// Font size of tick labels, legend entries and the notes under the title \[px\].
pub const TICK_PX: u32 = 12;
/// Trace width \[px\]: 2 keeps a trace visible in a PNG scaled down in a README.
pub const TRACE_PX: u32 = 2;
