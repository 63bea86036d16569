//! The plots of tables.md: return against the filter ratio per mix, ours solid with
//! its interval band and the paper's dashed in the same colour.

use std::path::Path;

use super::analysis::Analysis;
use super::keys::{Agent, Env, Mix, Ratio, Row};
use super::paper;
use crate::plot::{band_chart_svg, Line};

/// The agents plotted, in the order tables.md links them (bc-sample has no paper
/// numbers to plot beside).
pub const AGENTS: [Agent; 2] = [Agent::Bc, Agent::Vdn];

/// The agent's name in plot titles and file names.
pub fn title(agent: Agent) -> &'static str {
    match agent {
        Agent::Bc => "BC",
        Agent::BcSample => "BC-sample",
        Agent::Vdn => "VDN",
    }
}

/// `<env>-bc.svg`, `<env>-vdn.svg`.
pub fn file_name(env: Env, agent: Agent) -> String {
    format!("{}-{}.svg", env.dir(), title(agent).to_lowercase())
}

/// Two lines per mix: ours over the ratios with results, with its band, and the
/// paper's over every ratio.
pub fn lines(a: &Analysis, env: Env, agent: Agent) -> Vec<Line> {
    let mut lines = Vec::new();
    for mix in Mix::ALL {
        let row = Row { env, mix, agent };
        let cis: Vec<(f64, _)> = Ratio::ALL
            .into_iter()
            .filter_map(|r| a.cells.get(&row.at(r)).map(|c| (r.value(), *c)))
            .collect();
        lines.push(Line {
            name: format!("{} (mpeds)", mix.label()),
            points: cis.iter().map(|(x, c)| (*x, c.mean)).collect(),
            colour: mix.colour(),
            dashed: false,
            markers: true,
            band: cis
                .iter()
                .map(|(x, c)| {
                    (
                        *x,
                        c.low().unwrap_or(f64::NAN),
                        c.high().unwrap_or(f64::NAN),
                    )
                })
                .collect(),
        });
        if env.paper().is_none() {
            continue;
        }
        lines.push(Line {
            name: format!("{} (paper)", mix.label()),
            points: Ratio::ALL
                .into_iter()
                .filter_map(|r| Some((r.value(), paper::number(row.at(r))?)))
                .collect(),
            colour: mix.colour(),
            dashed: true,
            markers: false,
            band: Vec::new(),
        });
    }
    lines
}

/// The SVG text of `agent`'s plot in `env`; `path` is the file it is for, for
/// error messages.
pub fn svg(path: &Path, a: &Analysis, env: Env, agent: Agent) -> Result<String, String> {
    band_chart_svg(
        path,
        &format!("{}: {} test return", env.dir(), title(agent)),
        "filter ratio",
        "test return per agent",
        &lines(a, env, agent),
        "95 % CI over seeds",
    )
}
