//! Writing the stream replay's outputs: the long-form EST.csv and the associations.

use super::read::Image;
use crate::ReplayError;
use crate::log::write_number;
use crate::pixels::RawImage;
use std::io::Write;
use vislink_stream::StreamEstimator;

/// The long-form EST.csv.
pub(super) struct Estimates<W: Write> {
    pub(super) csv: csv::Writer<W>,
    pub(super) name: String,
    pub(super) text: String,
    pub(super) raw: Option<RawImage>,
    /// Whether the estimator runs the filter: the 1-sigma columns follow.
    pub(super) filtered: bool,
    pub(super) rows: u64,
}

impl<W: Write> Estimates<W> {
    /// The writer of EST.csv to `out`, its header written: `t,id,X,Y,Z,measured,associated`
    /// (`u,v,z` for raw pixels), and with the filter `sigma_X,sigma_Y,sigma_Z`
    /// (`sigma_u,sigma_v,sigma_z`).
    pub(super) fn new(
        out: W,
        name: &str,
        raw: Option<RawImage>,
        filtered: bool,
    ) -> Result<Self, ReplayError> {
        let mut w = Estimates {
            csv: csv::Writer::from_writer(out),
            name: name.to_string(),
            text: String::new(),
            raw,
            filtered,
            rows: 0,
        };
        let (names, sigmas) = if w.raw.is_some() {
            (["u", "v", "z"], ["sigma_u", "sigma_v", "sigma_z"])
        } else {
            (["X", "Y", "Z"], ["sigma_X", "sigma_Y", "sigma_Z"])
        };
        let mut header = vec!["t", "id"];
        header.extend(names);
        header.extend(["measured", "associated"]);
        if filtered {
            header.extend(sigmas);
        }
        w.csv.write_record(header).map_err(|e| w.failed(e))?;
        Ok(w)
    }

    pub(super) fn failed(&self, e: csv::Error) -> ReplayError {
        output_error(&self.name, e)
    }

    /// One row per live track at `t`; `measured` where the track was observed since
    /// `since` (the previous INPUTS row), `associated` where that observation was an
    /// unlabelled detection given to it; with the filter the track's 1-sigma (for raw
    /// pixels, `σ_u, σ_v` of the covariance of `X, Y` through the lens to first order, empty
    /// where the lens gives no pixel).
    pub(super) fn write(
        &mut self,
        t: f64,
        stream: &StreamEstimator,
        since: Option<f64>,
    ) -> Result<(), ReplayError> {
        let result = (|| {
            for (i, (track, s)) in stream
                .tracks()
                .iter()
                .zip(stream.state().chunks_exact(3))
                .enumerate()
            {
                write_number(&mut self.csv, &mut self.text, t)?;
                self.csv.write_field(track.id())?;
                match &self.raw {
                    None => {
                        write_number(&mut self.csv, &mut self.text, s[0])?;
                        write_number(&mut self.csv, &mut self.text, s[1])?;
                    }
                    Some(image) => match image.to_raw(s[0], s[1]) {
                        Some((u, v)) => {
                            write_number(&mut self.csv, &mut self.text, u)?;
                            write_number(&mut self.csv, &mut self.text, v)?;
                        }
                        None => {
                            self.csv.write_field("")?;
                            self.csv.write_field("")?;
                        }
                    },
                }
                write_number(&mut self.csv, &mut self.text, s[2])?;
                let measured = match since {
                    Some(since) => track.last_seen() > since,
                    None => track.last_seen() == t,
                };
                self.csv.write_field(if measured { "1" } else { "0" })?;
                let associated = measured && track.associated();
                self.csv.write_field(if associated { "1" } else { "0" })?;
                if let (true, Some(p), Some(sigma)) =
                    (self.filtered, stream.covariance(), stream.sigma(i))
                {
                    let at = |a: usize, b: usize| p[9 * i + 3 * a + b];
                    let image = match &self.raw {
                        None => Some((sigma[0], sigma[1])),
                        Some(raw) => raw.sigma_raw(s[0], s[1], [at(0, 0), at(0, 1), at(1, 1)]),
                    };
                    match image {
                        Some((su, sv)) => {
                            write_number(&mut self.csv, &mut self.text, su)?;
                            write_number(&mut self.csv, &mut self.text, sv)?;
                        }
                        None => {
                            self.csv.write_field("")?;
                            self.csv.write_field("")?;
                        }
                    }
                    write_number(&mut self.csv, &mut self.text, sigma[2])?;
                }
                self.csv.write_record(std::iter::empty::<&[u8]>())?;
                self.rows += 1;
            }
            Ok(())
        })();
        result.map_err(|e| self.failed(e))
    }
}

/// `--associations A.csv`: every unlabelled detection's TRACKS.csv line, its time, the track
/// it was given (empty: none) and its distance to the corrected prediction.
pub(super) struct Associations<'w> {
    pub(super) csv: csv::Writer<&'w mut dyn Write>,
    pub(super) name: String,
    pub(super) text: String,
    /// With the filter, a last column: the squared Mahalanobis distance.
    pub(super) filtered: bool,
}

impl<'w> Associations<'w> {
    /// The writer of the associations to `out`, its header written:
    /// `line,t,track,distance_px,correction_px,corrected,identity_score,correction_score`
    /// (whether the image's common-motion correction was applied, and the scores of the
    /// identity and of the best correction that chose it), and with the filter
    /// `mahalanobis2` (the squared Mahalanobis distance the gate tested).
    pub(super) fn new(
        out: &'w mut dyn Write,
        name: &str,
        filtered: bool,
    ) -> Result<Self, ReplayError> {
        let mut a = Associations {
            csv: csv::Writer::from_writer(out),
            name: name.to_string(),
            text: String::new(),
            filtered,
        };
        let mut header = vec![
            "line",
            "t",
            "track",
            "distance_px",
            "correction_px",
            "corrected",
            "identity_score",
            "correction_score",
        ];
        if filtered {
            header.push("mahalanobis2");
        }
        a.csv.write_record(header).map_err(|e| a.failed(e))?;
        Ok(a)
    }

    pub(super) fn failed(&self, e: csv::Error) -> ReplayError {
        output_error(&self.name, e)
    }

    pub(super) fn write(
        &mut self,
        image: &Image,
        report: &vislink_stream::AssociationReport,
    ) -> Result<(), ReplayError> {
        let result = (|| {
            let rows = image
                .ids
                .iter()
                .zip(&image.values)
                .zip(&image.lines)
                .filter(|((id, _), _)| id.is_empty());
            for (k, (((_, &(x, y, _)), &line), given)) in rows.zip(&report.detections).enumerate() {
                write_number(&mut self.csv, &mut self.text, line as f64)?;
                write_number(&mut self.csv, &mut self.text, image.t)?;
                match given {
                    Some((id, distance)) => {
                        self.csv.write_field(&**id)?;
                        write_number(&mut self.csv, &mut self.text, *distance)?;
                    }
                    None => {
                        self.csv.write_field("")?;
                        self.csv.write_field("")?;
                    }
                }
                let shift = report.correction.map_or(0.0, |c| c.shift((x, y)));
                write_number(&mut self.csv, &mut self.text, shift)?;
                self.write_choice(report.correction.as_ref())?;
                if self.filtered {
                    match report.mahalanobis.get(k).copied().flatten() {
                        Some(d2) => write_number(&mut self.csv, &mut self.text, d2)?,
                        None => self.csv.write_field("")?,
                    }
                }
                self.csv.write_record(std::iter::empty::<&[u8]>())?;
            }
            Ok(())
        })();
        result.map_err(|e| self.failed(e))
    }
}

impl Associations<'_> {
    /// The common-motion choice: `corrected` (1 or 0) and the two scores (empty where no
    /// hypothesis was scored).
    fn write_choice(
        &mut self,
        correction: Option<&vislink_stream::Correction>,
    ) -> Result<(), csv::Error> {
        let Some(c) = correction else {
            for _ in 0..3 {
                self.csv.write_field("")?;
            }
            return Ok(());
        };
        self.csv.write_field(if c.corrected { "1" } else { "0" })?;
        for score in [c.scores.identity, c.scores.correction] {
            match score.is_finite() {
                true => write_number(&mut self.csv, &mut self.text, score)?,
                false => self.csv.write_field("")?,
            }
        }
        Ok(())
    }
}

/// A write error of the output `file`.
fn output_error(file: &str, e: csv::Error) -> ReplayError {
    ReplayError::Output {
        file: file.to_string(),
        message: e.to_string(),
    }
}
