//! The floor of a link: a ping and its echo between two Zenoh sessions configured as the
//! bridges are ([`crate::zenoh_config`]: peers over TCP, no scouting; express puts that block
//! rather than drop), for `aware bench latency --bridge`. The echo listens, the ping connects.

use std::time::{Duration, Instant};

use zenoh::Wait;
use zenoh::qos::CongestionControl;

use crate::Settings;

fn session(connect: &[String], listen: &[String]) -> Result<zenoh::Session, String> {
    let settings = Settings {
        connect: connect.to_vec(),
        listen: listen.to_vec(),
        ..Settings::default()
    };
    zenoh::open(crate::zenoh_config(&settings)?)
        .wait()
        .map_err(|e| format!("zenoh: cannot open a session: {e}"))
}

type Channel = zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>;

/// A session's two ends: a publisher on `<prefix>/<send>` and a subscriber of
/// `<prefix>/<receive>`.
fn ends(
    session: &zenoh::Session,
    prefix: &str,
    send: &str,
    receive: &str,
) -> Result<
    (
        zenoh::pubsub::Publisher<'static>,
        zenoh::pubsub::Subscriber<Channel>,
    ),
    String,
> {
    let publisher = session
        .declare_publisher(format!("{prefix}/{send}"))
        .congestion_control(CongestionControl::Block)
        .express(true)
        .wait()
        .map_err(|e| format!("zenoh: cannot publish on {prefix}/{send}: {e}"))?;
    let subscriber = session
        .declare_subscriber(format!("{prefix}/{receive}"))
        .wait()
        .map_err(|e| format!("zenoh: cannot subscribe to {prefix}/{receive}: {e}"))?;
    Ok((publisher, subscriber))
}

/// The echo: listens on `endpoint` and answers every ping on `<prefix>/ping` with its payload
/// on `<prefix>/pong`, until a ping of one byte.
pub fn echo(endpoint: &str, prefix: &str) -> Result<(), String> {
    let session = session(&[], &[endpoint.to_string()])?;
    let (pong, pings) = ends(&session, prefix, "pong", "ping")?;
    loop {
        let sample = pings
            .recv()
            .map_err(|e| format!("zenoh: the pings ended: {e}"))?;
        let payload = sample.payload().to_bytes();
        if payload.len() == 1 {
            break;
        }
        pong.put(payload.to_vec())
            .wait()
            .map_err(|e| format!("zenoh: cannot answer a ping: {e}"))?;
    }
    let _ = session.close().wait();
    Ok(())
}

/// One-way latencies (µs, half of each round trip) of `count` pings to the echo at
/// `endpoint`, `gap` apart, after `warmup` unmeasured ones; then tells the echo to end. Waits
/// up to `patience` for the echo's first answer.
pub fn ping(
    endpoint: &str,
    prefix: &str,
    count: u64,
    warmup: u64,
    gap: Duration,
    patience: Duration,
) -> Result<Vec<f64>, String> {
    let session = session(&[endpoint.to_string()], &[])?;
    let (ping, pongs) = ends(&session, prefix, "ping", "pong")?;
    let send = |seq: u64| {
        ping.put(seq.to_le_bytes().to_vec())
            .wait()
            .map_err(|e| format!("zenoh: cannot ping: {e}"))
    };
    // Until the echo answers: the link and both sides' declarations take a moment.
    let deadline = Instant::now() + patience;
    loop {
        send(u64::MAX)?;
        let answer = pongs
            .recv_timeout(Duration::from_millis(50))
            .map_err(|e| format!("zenoh: the echo's answers ended: {e}"))?;
        if answer.is_some() {
            break;
        }
        if Instant::now() > deadline {
            return Err(format!(
                "the Zenoh echo at {endpoint} did not answer within {} s",
                patience.as_secs()
            ));
        }
    }
    // Answers to the pings of the wait that arrive late are not the ones measured.
    std::thread::sleep(Duration::from_millis(100));
    while let Ok(Some(_)) = pongs.try_recv() {}
    let mut samples = Vec::with_capacity(count as usize);
    for seq in 0..warmup + count {
        std::thread::sleep(gap);
        let t0 = Instant::now();
        send(seq)?;
        let answer = pongs
            .recv_timeout(patience)
            .map_err(|e| format!("zenoh: the echo's answers ended: {e}"))?
            .ok_or_else(|| format!("the Zenoh echo did not answer ping {seq}"))?;
        let elapsed = t0.elapsed();
        if answer.payload().to_bytes().as_ref() != seq.to_le_bytes() {
            return Err(format!("the Zenoh echo answered another ping than {seq}"));
        }
        if seq >= warmup {
            samples.push(elapsed.as_secs_f64() * 1e6 / 2.0);
        }
    }
    ping.put(vec![0u8])
        .wait()
        .map_err(|e| format!("zenoh: cannot end the echo: {e}"))?;
    let _ = session.close().wait();
    Ok(samples)
}
