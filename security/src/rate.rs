//! A global request rate limit: a token bucket refilled at `per_s` requests per second that
//! holds at most one second of requests (and at least one).

use std::sync::Mutex;
use std::time::Instant;

/// A token bucket shared by every connection of a server.
#[derive(Debug)]
pub struct RateLimiter {
    per_s: f64,
    burst: f64,
    bucket: Mutex<(f64, Instant)>,
}

impl RateLimiter {
    /// A full bucket for `per_s` requests per second (`per_s` > 0).
    pub fn new(per_s: f64) -> Self {
        let burst = per_s.max(1.0);
        RateLimiter {
            per_s,
            burst,
            bucket: Mutex::new((burst, Instant::now())),
        }
    }

    /// The configured rate, requests per second.
    pub fn per_s(&self) -> f64 {
        self.per_s
    }

    /// Takes one request from the bucket; false when it is empty.
    pub fn try_acquire(&self) -> bool {
        let mut bucket = self.bucket.lock().unwrap_or_else(|e| e.into_inner());
        let now = Instant::now();
        let (tokens, last) = *bucket;
        let tokens = (tokens + now.duration_since(last).as_secs_f64() * self.per_s).min(self.burst);
        if tokens >= 1.0 {
            *bucket = (tokens - 1.0, now);
            true
        } else {
            *bucket = (tokens, now);
            false
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn burst_then_refill() {
        let r = RateLimiter::new(20.0);
        let granted = (0..100).filter(|_| r.try_acquire()).count();
        // One second of burst; at most a token or two more refill while the loop runs.
        assert!((20..=22).contains(&granted), "{granted}");
        std::thread::sleep(std::time::Duration::from_millis(120));
        assert!(r.try_acquire(), "refilled after 120 ms at 20/s");
    }

    #[test]
    fn slow_rate_still_allows_one() {
        let r = RateLimiter::new(0.5);
        assert!(r.try_acquire());
        assert!(!r.try_acquire());
    }
}
