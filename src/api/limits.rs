//! Per-client budgets: token buckets per API key (robots get their own, larger budget)
//! and per client address for wrong keys.

use std::collections::HashMap;
use std::hash::Hash;
use std::net::IpAddr;
use std::sync::Mutex;
use std::time::{Duration, Instant};

use uuid::Uuid;

use crate::config::LimitSettings;
use crate::domain::Role;

/// Buckets are dropped once full again (an idle client is the same as a new one); the
/// map is swept only when it grew past this, so a sweep is rare and never per request.
const SWEEP_ABOVE: usize = 4096;

struct Bucket {
    tokens: f64,
    at: Instant,
}

/// A token bucket per key: `rate` tokens a second, at most `burst` held.
pub struct RateLimiter<K> {
    rate: f64,
    burst: f64,
    buckets: Mutex<Buckets<K>>,
}

struct Buckets<K> {
    map: HashMap<K, Bucket>,
    sweep_above: usize,
}

impl<K: Hash + Eq + Clone> RateLimiter<K> {
    /// `None` when `rate` is 0 (no limit).
    pub fn new(rate: u32, burst: u32) -> Option<Self> {
        (rate > 0).then(|| Self {
            rate: f64::from(rate),
            burst: f64::from(burst.max(1)),
            buckets: Mutex::new(Buckets {
                map: HashMap::new(),
                sweep_above: SWEEP_ABOVE,
            }),
        })
    }

    /// Spends one token of `key`'s budget, or says how long until one is there.
    pub fn take(&self, key: &K) -> Result<(), Duration> {
        self.with_bucket(key, |bucket| {
            if bucket.tokens >= 1.0 {
                bucket.tokens -= 1.0;
                true
            } else {
                false
            }
        })
    }

    /// Whether `key` has a token left, without spending it.
    pub fn check(&self, key: &K) -> Result<(), Duration> {
        self.with_bucket(key, |bucket| bucket.tokens >= 1.0)
    }

    fn with_bucket(&self, key: &K, f: impl FnOnce(&mut Bucket) -> bool) -> Result<(), Duration> {
        let now = Instant::now();
        let mut buckets = self.buckets.lock().unwrap_or_else(|e| e.into_inner());
        if buckets.map.len() > buckets.sweep_above {
            let (rate, burst) = (self.rate, self.burst);
            buckets
                .map
                .retain(|_, b| b.tokens + now.duration_since(b.at).as_secs_f64() * rate < burst);
            buckets.sweep_above = (buckets.map.len() * 2).max(SWEEP_ABOVE);
        }
        let bucket = buckets.map.entry(key.clone()).or_insert(Bucket {
            tokens: self.burst,
            at: now,
        });
        let refill = now.duration_since(bucket.at).as_secs_f64() * self.rate;
        bucket.tokens = (bucket.tokens + refill).min(self.burst);
        bucket.at = now;
        if f(bucket) {
            Ok(())
        } else {
            Err(Duration::from_secs_f64((1.0 - bucket.tokens) / self.rate))
        }
    }
}

/// Every budget the API enforces.
pub struct Limits {
    robot: Option<RateLimiter<Uuid>>,
    key: Option<RateLimiter<Uuid>>,
    auth_failures: Option<RateLimiter<IpAddr>>,
}

impl Limits {
    pub fn new(settings: &LimitSettings) -> Self {
        // Failures are counted per minute; the bucket holds a minute's worth.
        let per_min = settings.auth_failures_per_min;
        Self {
            robot: RateLimiter::new(settings.robot_rate, settings.robot_burst),
            key: RateLimiter::new(settings.key_rate, settings.key_burst),
            auth_failures: (per_min > 0).then(|| RateLimiter {
                rate: f64::from(per_min) / 60.0,
                burst: f64::from(per_min),
                buckets: Mutex::new(Buckets {
                    map: HashMap::new(),
                    sweep_above: SWEEP_ABOVE,
                }),
            }),
        }
    }

    /// Spends one request of a key's budget.
    pub fn take_request(&self, key_id: Uuid, role: Role) -> Result<(), Duration> {
        let limiter = match role {
            Role::Robot => &self.robot,
            Role::Operator | Role::Admin => &self.key,
        };
        limiter.as_ref().map_or(Ok(()), |l| l.take(&key_id))
    }

    /// Whether `addr` may still have a key checked against the store.
    pub fn auth_allowed(&self, addr: IpAddr) -> Result<(), Duration> {
        self.auth_failures
            .as_ref()
            .map_or(Ok(()), |l| l.check(&addr))
    }

    /// Counts a wrong key from `addr`; `Err` once its budget is spent.
    pub fn auth_failed(&self, addr: IpAddr) -> Result<(), Duration> {
        self.auth_failures
            .as_ref()
            .map_or(Ok(()), |l| l.take(&addr))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_bucket_allows_its_burst_then_says_when_to_retry() {
        let limiter = RateLimiter::new(2, 3).unwrap();
        for _ in 0..3 {
            assert!(limiter.take(&1).is_ok());
        }
        let wait = limiter.take(&1).unwrap_err();
        assert!(
            wait <= Duration::from_millis(500) && wait > Duration::ZERO,
            "{wait:?}"
        );
        assert!(limiter.check(&1).is_err());
        // another key has its own budget
        assert!(limiter.take(&2).is_ok());
    }

    #[test]
    fn a_rate_of_zero_is_no_limit() {
        assert!(RateLimiter::<u8>::new(0, 10).is_none());
    }

    #[test]
    fn full_buckets_are_swept_when_the_map_grows() {
        let limiter = RateLimiter::new(1_000_000, 1).unwrap();
        for key in 0..(SWEEP_ABOVE as u32 * 3) {
            limiter.take(&key).unwrap();
        }
        let len = limiter.buckets.lock().unwrap().map.len();
        assert!(len < SWEEP_ABOVE * 3, "{len} buckets kept");
    }
}
