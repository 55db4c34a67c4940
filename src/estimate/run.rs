//! [`run_estimate`]: `linkgen estimate` end to end, three threads (reading and
//! parsing, filter and Phi_d2, formatting and writing).

use std::time::Instant;

use super::outcome::{self, FailureTally};
use super::output::{rejects_path, with_outputs};
use super::reader::{process, wants_sd, Purpose, BATCH};
use super::writer::{write_output, ChannelSink, OutRec};
use super::{EstimateArgs, EstimateError, Session, Summary};

/// `linkgen estimate`: reads `--input` row by row, writes `--output` (via a
/// temporary file renamed on success), and with `--keep-going` the rejects file.
/// Three threads: reading and parsing, filter and Phi_d2, formatting and writing.
pub fn run_estimate(args: &EstimateArgs) -> Result<Summary, EstimateError> {
    let start = Instant::now();
    let mut log = args.log.clone();
    log.phi_r = args.phi_r;
    let log = &log;
    let s = Session::new(log)?;
    let with_sd = wants_sd(log);
    let inputs = [log.input.as_path(), s.spec_path.as_path()];
    let ((mut read, rows, status, failures, spans), stale) =
        with_outputs(&args.output, &inputs, log.keep_going, |dest, rejects| {
            let (tx, rx) = std::sync::mpsc::sync_channel::<Vec<OutRec>>(4);
            std::thread::scope(|scope| {
                let writer = scope.spawn(move || write_output(dest, with_sd, rx));
                let mut sink = ChannelSink {
                    batch: Vec::with_capacity(BATCH),
                    tx,
                };
                let mut tally = outcome::TallySink {
                    inner: &mut sink,
                    tally: FailureTally::default(),
                };
                let read = process(&s, log, Purpose::Loads, &mut tally, rejects).and_then(|r| {
                    let failures = std::mem::take(&mut tally.tally);
                    sink.send()?;
                    Ok((r, failures))
                });
                drop(sink);
                let written = writer
                    .join()
                    .map_err(|_| EstimateError::Args("the writer thread panicked".into()))?;
                match (read, written) {
                    (_, Err(e)) => Err(e),
                    (Err(e), _) => Err(e),
                    (Ok((read, failures)), Ok((rows, counts, spans))) => Ok((read, rows, counts, failures, spans)),
                }
            })
        })?;
    read.notes.extend(stale);
    Ok(Summary {
        input: log.input.clone(),
        output: args.output.clone(),
        rejects: log.keep_going.then(|| rejects_path(&args.output)),
        linkage: s.linkage.name().into(),
        variant: s.variant.name().into(),
        read,
        rows_written: rows,
        status,
        with_sd,
        bandwidth: s.bandwidth,
        ill_conditioned: spans,
        seconds: start.elapsed().as_secs_f64(),
        failures,
        max_failed_share: log.max_failed_share,
    })
}
