//! `quadloop-delay-proxy`: a TCP relay that holds every byte for a set time in each direction,
//! so that the two-host tests can put a delay on the link where the kernel has no netem
//! (`sch_netem`). It accepts on `--listen`, connects each accepted stream to `--to`, and relays
//! both ways, each chunk written `delay` after it was read, in order. Standard input sets the
//! delay (`delay <ms>` per line); its end (the test gone) ends the proxy. It says `listening`
//! on standard output once it accepts.
//!
//! It stands for a network link, which the hosts' CPU load does not slow: it runs SCHED_FIFO
//! where permitted, as the bridges it sits between do, so that a busy machine delays the loop's
//! own processes, not the link the test set.

use std::io::{BufRead, Read, Write};
use std::net::{Shutdown, TcpListener, TcpStream};
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use clap::Parser;

/// Relays TCP from --listen to --to, each way delayed by --delay-ms (changed by `delay <ms>`
/// lines on standard input; end of input ends it).
#[derive(Parser)]
#[command(name = "quadloop-delay-proxy", version)]
struct Cli {
    /// Where to accept, e.g. 127.0.0.1:7448.
    #[arg(long)]
    listen: String,
    /// Where to relay each accepted stream to, e.g. 10.77.0.2:7447.
    #[arg(long)]
    to: String,
    /// The delay each way, ms.
    #[arg(long, default_value_t = 0)]
    delay_ms: u64,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    // Before any thread is spawned: they inherit the policy.
    let scheduling = rt::RtOptions {
        scheduling: rt::Scheduling::Auto,
        ..Default::default()
    };
    let (_rt, warnings) = scheduling.apply();
    for w in warnings {
        eprintln!("delay-proxy: {w}");
    }
    let delay_us = Arc::new(AtomicU64::new(cli.delay_ms * 1000));
    let listener = match TcpListener::bind(&cli.listen) {
        Ok(l) => l,
        Err(e) => {
            eprintln!("delay-proxy: --listen {}: {e}", cli.listen);
            return ExitCode::from(2);
        }
    };
    {
        let delay_us = Arc::clone(&delay_us);
        std::thread::spawn(move || {
            for line in std::io::stdin().lock().lines() {
                let Ok(line) = line else { break };
                match line
                    .strip_prefix("delay ")
                    .map(|ms| ms.trim().parse::<u64>())
                {
                    Some(Ok(ms)) => delay_us.store(ms * 1000, Ordering::Relaxed),
                    _ => eprintln!("delay-proxy: not `delay <ms>`: {line}"),
                }
            }
            std::process::exit(0);
        });
    }
    println!("listening");
    let _ = std::io::stdout().flush();
    for client in listener.incoming() {
        let Ok(client) = client else { continue };
        // The far end not answering yet: drop the stream, the connecting side retries.
        let Ok(server) = TcpStream::connect(&cli.to) else {
            continue;
        };
        for s in [&client, &server] {
            let _ = s.set_nodelay(true);
        }
        let (Ok(c2), Ok(s2)) = (client.try_clone(), server.try_clone()) else {
            continue;
        };
        relay(client, s2, Arc::clone(&delay_us));
        relay(server, c2, Arc::clone(&delay_us));
    }
    ExitCode::SUCCESS
}

/// Relays `from` to `to`, each chunk held until its read time plus the delay.
fn relay(mut from: TcpStream, mut to: TcpStream, delay_us: Arc<AtomicU64>) {
    let (tx, rx) = mpsc::channel::<(Instant, Vec<u8>)>();
    std::thread::spawn(move || {
        let mut buf = [0u8; 64 * 1024];
        while let Ok(n @ 1..) = from.read(&mut buf) {
            if tx.send((Instant::now(), buf[..n].to_vec())).is_err() {
                break;
            }
        }
        let _ = from.shutdown(Shutdown::Both);
    });
    std::thread::spawn(move || {
        for (read_at, bytes) in rx {
            let due = read_at + Duration::from_micros(delay_us.load(Ordering::Relaxed));
            // The delay is what this proxy is for: hold the chunk until it is due.
            if let Some(wait) = due.checked_duration_since(Instant::now()) {
                std::thread::sleep(wait);
            }
            if to.write_all(&bytes).is_err() {
                break;
            }
        }
        let _ = to.shutdown(Shutdown::Both);
    });
}
