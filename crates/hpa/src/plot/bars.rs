//! Grouped bars: for every case (a category) one bar per strategy (a group), one panel per
//! metric. The summary figure of `hpa reproduce` compares standard therapy with the MPC presets.

use anyhow::Result;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::style::{GRID, INK, RANGE_FILL};
use super::{FONT, draw_err};

/// One metric over every category and group.
#[derive(Debug, Clone)]
pub struct BarPanel {
    pub title: String,
    pub y_label: String,
    /// `values[category][group]`; `None` draws no bar.
    pub values: Vec<Vec<Option<f64>>>,
    /// Decimals of the labels written above the bars.
    pub decimals: usize,
    /// Fixed top of the y axis (otherwise from the data).
    pub y_max: Option<f64>,
    /// A band to shade `(low, high, label)` (a limit or a target range).
    pub band: Option<(f64, f64)>,
}

/// A figure of grouped bar panels.
#[derive(Debug, Clone)]
pub struct BarFigure {
    pub title: String,
    pub subtitle: Option<String>,
    /// Two-line labels of the categories.
    pub categories: Vec<(String, String)>,
    /// Legend label and colour of each group.
    pub groups: Vec<(String, RGBColor)>,
    pub panels: Vec<BarPanel>,
    pub width: u32,
    pub panel_height: u32,
}

const HEADER_PX: u32 = 130;
const FOOT_PX: u32 = 70;
const Y_AXIS_PX: u32 = 96;

impl BarFigure {
    /// Size in pixels.
    pub fn size(&self) -> (u32, u32) {
        (
            self.width,
            HEADER_PX + self.panel_height * self.panels.len() as u32 + FOOT_PX,
        )
    }

    pub(super) fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<()> {
        root.fill(&WHITE).map_err(draw_err)?;
        let (w, _) = root.dim_in_pixel();
        let center = Pos::new(HPos::Center, VPos::Top);
        root.draw(&Text::new(
            self.title.clone(),
            (w as i32 / 2, 16),
            (FONT, 30)
                .into_font()
                .style(FontStyle::Bold)
                .color(&INK)
                .pos(center),
        ))
        .map_err(draw_err)?;
        if let Some(s) = &self.subtitle {
            root.draw(&Text::new(
                s.clone(),
                (w as i32 / 2, 56),
                (FONT, 19)
                    .into_font()
                    .color(&RGBColor(90, 90, 90))
                    .pos(center),
            ))
            .map_err(draw_err)?;
        }
        // Legend.
        let font = (FONT, 19).into_font();
        let widths: Vec<u32> = self
            .groups
            .iter()
            .map(|(l, _)| 34 + font.box_size(l).map(|b| b.0).unwrap_or(200) + 30)
            .collect();
        let mut x = (w.saturating_sub(widths.iter().sum::<u32>()) / 2) as i32;
        let cy = 102;
        for ((label, c), wd) in self.groups.iter().zip(&widths) {
            root.draw(&Rectangle::new(
                [(x, cy - 10), (x + 24, cy + 10)],
                c.filled(),
            ))
            .map_err(draw_err)?;
            root.draw(&Text::new(
                label.clone(),
                (x + 34, cy),
                font.clone()
                    .color(&INK)
                    .pos(Pos::new(HPos::Left, VPos::Center)),
            ))
            .map_err(draw_err)?;
            x += *wd as i32;
        }

        let (_, mut rest) = root.split_vertically(HEADER_PX);
        let n = self.panels.len();
        for (i, p) in self.panels.iter().enumerate() {
            let last = i + 1 == n;
            let h = self.panel_height + if last { FOOT_PX } else { 0 };
            let (area, below) = rest.split_vertically(h);
            rest = below;
            self.draw_panel(root, &area, p, last)?;
        }
        Ok(())
    }

    fn draw_panel<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
        area: &DrawingArea<DB, Shift>,
        p: &BarPanel,
        last: bool,
    ) -> Result<()> {
        let nc = self.categories.len().max(1);
        let ng = self.groups.len().max(1);
        let data_max = p
            .values
            .iter()
            .flatten()
            .flatten()
            .fold(0.0f64, |a, &b| a.max(b));
        let y_top = p
            .y_max
            .unwrap_or(if data_max > 0.0 { data_max * 1.2 } else { 1.0 });
        let fmt_y = |v: &f64| {
            if y_top < 5.0 {
                format!("{v:.1}")
            } else {
                format!("{v:.0}")
            }
        };
        let mut chart = ChartBuilder::on(area)
            .margin_left(14)
            .margin_right(36)
            .margin_top(6)
            .caption(&p.title, (FONT, 21).into_font().style(FontStyle::Bold))
            .x_label_area_size(if last { FOOT_PX } else { 0 })
            .y_label_area_size(Y_AXIS_PX)
            .build_cartesian_2d(0.0..nc as f64, 0.0..y_top)
            .map_err(draw_err)?;
        chart
            .configure_mesh()
            .disable_x_mesh()
            .x_labels(0)
            .bold_line_style(GRID.stroke_width(1))
            .light_line_style(RGBColor(245, 245, 245).stroke_width(1))
            .y_max_light_lines(1)
            .y_labels(6)
            .y_label_formatter(&fmt_y)
            .y_desc(p.y_label.clone())
            .label_style((FONT, 18).into_font().color(&INK))
            .axis_desc_style((FONT, 20).into_font().color(&INK))
            .axis_style(INK.stroke_width(1))
            .draw()
            .map_err(draw_err)?;
        if let Some((lo, hi)) = p.band {
            chart
                .draw_series(std::iter::once(Rectangle::new(
                    [(0.0, lo.max(0.0)), (nc as f64, hi.min(y_top))],
                    RANGE_FILL.mix(0.75).filled(),
                )))
                .map_err(draw_err)?;
        }
        // Category separators.
        chart
            .draw_series((1..nc).map(|i| {
                PathElement::new(
                    vec![(i as f64, 0.0), (i as f64, y_top)],
                    RGBColor(200, 200, 200).stroke_width(1),
                )
            }))
            .map_err(draw_err)?;
        let bw = 0.8 / ng as f64;
        let label_font = (FONT, 15).into_font().color(&INK);
        for (ci, row) in p.values.iter().enumerate() {
            for (gi, v) in row.iter().enumerate() {
                let Some(v) = v else { continue };
                let x0 = ci as f64 + 0.1 + gi as f64 * bw;
                let color = self.groups.get(gi).map_or(INK, |g| g.1);
                chart
                    .draw_series(std::iter::once(Rectangle::new(
                        [(x0 + bw * 0.06, 0.0), (x0 + bw * 0.94, v.min(y_top))],
                        color.filled(),
                    )))
                    .map_err(draw_err)?;
                chart
                    .draw_series(std::iter::once(Text::new(
                        format!("{v:.*}", p.decimals),
                        (x0 + bw / 2.0, v.min(y_top) + y_top * 0.012),
                        label_font.clone().pos(Pos::new(HPos::Center, VPos::Bottom)),
                    )))
                    .map_err(draw_err)?;
            }
        }
        if last {
            let font = (FONT, 18).into_font().color(&INK);
            for (ci, (l1, l2)) in self.categories.iter().enumerate() {
                let (px, py) = chart.backend_coord(&(ci as f64 + 0.5, 0.0));
                for (k, s) in [l1, l2].iter().enumerate() {
                    root.draw(&Text::new(
                        (*s).clone(),
                        (px, py + 10 + 24 * k as i32),
                        font.clone().pos(Pos::new(HPos::Center, VPos::Top)),
                    ))
                    .map_err(draw_err)?;
                }
            }
        }
        Ok(())
    }
}
