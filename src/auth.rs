//! API keys: generation, hashing, and the authenticator the HTTP layer asks.
//!
//! Keys are 256-bit random secrets; only their SHA-256 is stored. A fast hash is
//! enough for secrets of that entropy (no password stretching needed), and lookups
//! go by hash, so the secret is never compared or logged in the clear.

use std::collections::HashMap;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, RwLock};
use std::time::{Duration, Instant};

use base64::Engine;
use base64::engine::general_purpose::URL_SAFE_NO_PAD;
use rand::RngCore;
use sha2::{Digest, Sha256};
use subtle::ConstantTimeEq;
use uuid::Uuid;

use crate::config::AuthSettings;
use crate::domain::{Actor, ApiKey, Role};
use crate::store::{KeyStore, Store, StoreError};

const KEY_PREFIX: &str = "cpmem_";
/// Characters after the prefix: 32 bytes in URL-safe base64 without padding.
const KEY_CHARS: usize = 43;

/// The caller of a request, once its key was verified.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Principal {
    pub key_id: Uuid,
    pub name: String,
    pub role: Role,
}

impl Principal {
    pub fn actor(&self) -> Actor {
        Actor {
            name: self.name.clone(),
            role: self.role,
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum AuthError {
    #[error("missing API key: send `Authorization: Bearer <key>`")]
    Missing,
    #[error("invalid or revoked API key")]
    Invalid,
    #[error(transparent)]
    Store(#[from] StoreError),
}

/// A new secret: `cpmem_` and 43 URL-safe characters (32 random bytes).
pub fn generate_secret() -> String {
    let mut bytes = [0u8; 32];
    rand::rng().fill_bytes(&mut bytes);
    format!("{KEY_PREFIX}{}", URL_SAFE_NO_PAD.encode(bytes))
}

pub fn hash_secret(secret: &str) -> String {
    hex::encode(Sha256::digest(secret.as_bytes()))
}

/// A key record for `secret`, ready to store.
pub fn new_key(name: &str, role: Role, secret: &str) -> ApiKey {
    ApiKey {
        id: Uuid::new_v4(),
        name: name.to_owned(),
        role,
        prefix: secret.chars().take(KEY_PREFIX.len() + 4).collect(),
        created_at: crate::store::now(),
        revoked_at: None,
    }
}

/// Creates a key and returns its secret, which is shown once and never stored.
pub async fn create_key(
    store: &dyn Store,
    name: &str,
    role: Role,
    actor: &Actor,
) -> Result<(ApiKey, String), StoreError> {
    let secret = generate_secret();
    let key = new_key(name, role, &secret);
    store.create_key(&key, &hash_secret(&secret), actor).await?;
    Ok((key, secret))
}

/// How to make a key of the right form, for messages that refuse one.
pub const HOW_TO_MAKE_A_KEY: &str = "make one with `cpmem keys create --role admin` (it \
     prints a new admin key, already registered) or with \
     `echo cpmem_$(head -c 32 /dev/urandom | base64 | tr '+/' '-_' | tr -d '=')`";

/// Why a string is not a cpmem key. Never holds the string itself.
#[derive(Debug, thiserror::Error)]
#[error(
    "CPMEM_ADMIN_KEY is not a cpmem key: {reason}. A key is `cpmem_` followed by 43 \
     characters from A-Z, a-z, 0-9, `-` and `_` (32 random bytes, URL-safe base64); {HOW_TO_MAKE_A_KEY}"
)]
pub struct KeyFormError {
    reason: String,
}

/// Checks that `secret` has the form [`generate_secret`] gives: a bootstrap key of another
/// form would either be guessable (`cpmem_a`) or never authenticate (`hunter2hunter2`).
pub fn check_key_form(secret: &str) -> Result<(), KeyFormError> {
    let refuse = |reason: String| Err(KeyFormError { reason });
    let Some(body) = secret.strip_prefix(KEY_PREFIX) else {
        return refuse(format!("it does not start with `{KEY_PREFIX}`"));
    };
    if body.len() != KEY_CHARS {
        return refuse(format!(
            "it has {} characters after `{KEY_PREFIX}` instead of {KEY_CHARS}",
            body.chars().count()
        ));
    }
    if !body
        .bytes()
        .all(|b| b.is_ascii_alphanumeric() || b == b'-' || b == b'_')
    {
        return refuse("it has characters outside A-Z, a-z, 0-9, `-` and `_`".into());
    }
    Ok(())
}

/// What happened to `CPMEM_ADMIN_KEY` at start.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Bootstrap {
    /// Stored now as the admin key `bootstrap-admin`.
    Registered,
    /// Already stored and live.
    Live,
    /// Stored and revoked: it stays revoked and grants nothing.
    Revoked,
}

/// Registers `CPMEM_ADMIN_KEY` as a stored admin key unless it already is. A revoked one is
/// not registered again: revoking it must outlast a restart.
pub async fn ensure_bootstrap_admin(
    store: &dyn Store,
    secret: &str,
) -> Result<Bootstrap, StoreError> {
    let hash = hash_secret(secret);
    if store.find_key(&hash).await?.is_some() {
        return Ok(Bootstrap::Live);
    }
    let key = new_key("bootstrap-admin", Role::Admin, secret);
    match store.create_key(&key, &hash, &Actor::cli()).await {
        Ok(()) => Ok(Bootstrap::Registered),
        // The hash is taken but no live key has it: revoked (unless another replica
        // registered it a moment ago).
        Err(StoreError::Conflict(_)) => Ok(match store.find_key(&hash).await? {
            Some(_) => Bootstrap::Live,
            None => Bootstrap::Revoked,
        }),
        Err(e) => Err(e),
    }
}

/// The secret of an `Authorization: Bearer` header, if it has cpmem's form.
fn bearer_secret(header: Option<&str>) -> Result<&str, AuthError> {
    let secret = header
        .and_then(|h| {
            h.strip_prefix("Bearer ")
                .or_else(|| h.strip_prefix("bearer "))
        })
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .ok_or(AuthError::Missing)?;
    if !secret.starts_with(KEY_PREFIX) || secret.len() > 128 {
        return Err(AuthError::Invalid);
    }
    Ok(secret)
}

/// How long a re-check may wait for the store, when a cached verification could answer
/// instead: a store that hangs rather than refuses must not stall the tick path.
const RECHECK_DEADLINE: Duration = Duration::from_millis(500);
/// After a failed re-check, the store is not asked again for this long: during an outage one
/// request a second finds out whether it is back, the others use the cache straight away.
const OUTAGE_PROBE: Duration = Duration::from_secs(1);

/// Verifies bearer keys against the store, with a cache so the tick path does not ask the
/// store on every request.
///
/// A verified key is trusted for `recheck` without asking the store; after that each use
/// asks again (so a revocation on another replica takes effect within `recheck`). If the
/// store cannot answer, a key verified within `grace` keeps working: ticks go on through a
/// store outage, and a key revoked just before one works on for at most `grace`.
pub struct Authenticator {
    store: Arc<dyn KeyStore>,
    cache: RwLock<HashMap<[u8; 32], Verified>>,
    recheck: Duration,
    grace: Duration,
    /// Milliseconds since `epoch` of the last re-check the store failed; 0: none since the
    /// store last answered.
    failed_at_ms: AtomicU64,
    epoch: Instant,
}

struct Verified {
    principal: Principal,
    at: Instant,
}

/// What the cache knows about a key.
enum Cached {
    /// Verified within `recheck`.
    Fresh(Principal),
    /// Verified within `grace`: usable if the store cannot answer.
    Stale(Principal),
    Unknown,
}

impl Authenticator {
    pub fn new(store: Arc<dyn KeyStore>, settings: &AuthSettings) -> Self {
        Self {
            store,
            cache: RwLock::new(HashMap::new()),
            recheck: Duration::from_secs(settings.recheck_secs),
            grace: Duration::from_secs(settings.outage_grace_secs),
            failed_at_ms: AtomicU64::new(0),
            epoch: Instant::now(),
        }
    }

    /// `header` is the value of `Authorization`, if any.
    pub async fn authenticate(&self, header: Option<&str>) -> Result<Principal, AuthError> {
        let secret = bearer_secret(header)?;
        let digest: [u8; 32] = Sha256::digest(secret.as_bytes()).into();
        let fallback = match self.cached(&digest) {
            Cached::Fresh(principal) => return Ok(principal),
            Cached::Stale(principal) if self.store_recently_failed() => return Ok(principal),
            Cached::Stale(principal) => Some(principal),
            Cached::Unknown => None,
        };
        let hash = hex::encode(digest);
        let lookup = self.store.find_key(&hash);
        let found = match &fallback {
            Some(_) => tokio::time::timeout(RECHECK_DEADLINE, lookup)
                .await
                .unwrap_or_else(|_| {
                    Err(StoreError::Unavailable(format!(
                        "no answer to a key lookup within {RECHECK_DEADLINE:?}"
                    )))
                }),
            None => lookup.await,
        };
        match found {
            Ok(Some(key)) => {
                self.store_answered();
                let principal = Principal {
                    key_id: key.id,
                    name: key.name,
                    role: key.role,
                };
                self.remember(digest, principal.clone());
                Ok(principal)
            }
            Ok(None) => {
                self.store_answered();
                self.forget(&digest);
                Err(AuthError::Invalid)
            }
            Err(StoreError::Unavailable(why)) => {
                self.store_failed(&why);
                fallback.ok_or(AuthError::Store(StoreError::Unavailable(why)))
            }
            Err(other) => Err(AuthError::Store(other)),
        }
    }

    /// The caller, if its key was verified moments ago (within the re-check interval);
    /// never asks the store. This is what a client address that sent too many wrong keys
    /// is still served with.
    pub fn recently_verified(&self, header: Option<&str>) -> Option<Principal> {
        let secret = bearer_secret(header).ok()?;
        match self.cached(&Sha256::digest(secret.as_bytes()).into()) {
            Cached::Fresh(principal) => Some(principal),
            Cached::Stale(_) | Cached::Unknown => None,
        }
    }

    fn cached(&self, digest: &[u8; 32]) -> Cached {
        let Ok(cache) = self.cache.read() else {
            return Cached::Unknown;
        };
        // The map finds the entry by hash; the constant-time check guards the final
        // equality so timing says nothing about how much of a digest matched.
        let Some((stored, verified)) = cache.get_key_value(digest) else {
            return Cached::Unknown;
        };
        if !bool::from(stored.ct_eq(digest)) {
            return Cached::Unknown;
        }
        let age = verified.at.elapsed();
        if age < self.recheck {
            Cached::Fresh(verified.principal.clone())
        } else if age < self.grace {
            Cached::Stale(verified.principal.clone())
        } else {
            Cached::Unknown
        }
    }

    fn remember(&self, digest: [u8; 32], principal: Principal) {
        if let Ok(mut cache) = self.cache.write() {
            let keep = self.recheck.max(self.grace);
            cache.retain(|_, v| v.at.elapsed() < keep);
            cache.insert(
                digest,
                Verified {
                    principal,
                    at: Instant::now(),
                },
            );
        }
    }

    fn forget(&self, digest: &[u8; 32]) {
        if let Ok(mut cache) = self.cache.write() {
            cache.remove(digest);
        }
    }

    fn store_recently_failed(&self) -> bool {
        let failed = self.failed_at_ms.load(Ordering::Relaxed);
        failed != 0 && self.now_ms().saturating_sub(failed) < OUTAGE_PROBE.as_millis() as u64
    }

    fn store_failed(&self, why: &str) {
        let before = self
            .failed_at_ms
            .swap(self.now_ms().max(1), Ordering::Relaxed);
        if before == 0 {
            tracing::warn!(
                error.message = why,
                grace_secs = self.grace.as_secs(),
                "the store cannot check API keys; keys verified within the grace period keep working"
            );
        }
    }

    fn store_answered(&self) {
        if self.failed_at_ms.swap(0, Ordering::Relaxed) != 0 {
            tracing::info!("the store checks API keys again");
        }
    }

    fn now_ms(&self) -> u64 {
        self.epoch.elapsed().as_millis() as u64
    }

    /// Forgets cached keys, e.g. right after a revocation on this replica.
    pub fn forget_all(&self) {
        if let Ok(mut cache) = self.cache.write() {
            cache.clear();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn secrets_are_unique_prefixed_and_hash_to_hex() {
        let a = generate_secret();
        let b = generate_secret();
        assert_ne!(a, b);
        assert!(a.starts_with(KEY_PREFIX));
        assert_eq!(a.len(), KEY_PREFIX.len() + 43);
        let h = hash_secret(&a);
        assert_eq!(h.len(), 64);
        assert_ne!(h, hash_secret(&b));
        assert_eq!(new_key("n", Role::Robot, &a).prefix, a[..10]);
    }

    #[test]
    fn only_keys_of_cpmem_s_own_form_pass_the_form_check() {
        for _ in 0..100 {
            check_key_form(&generate_secret()).unwrap();
        }
        let good = generate_secret();
        for bad in [
            "cpmem_a".to_owned(),
            "hunter2hunter2".to_owned(),
            format!("{good}x"),
            good[..good.len() - 1].to_owned(),
            format!("{}+", &good[..good.len() - 1]),
            format!("CPMEM_{}", &good[KEY_PREFIX.len()..]),
        ] {
            let error = check_key_form(&bad).unwrap_err().to_string();
            assert!(error.contains("cpmem keys create"), "{error}");
            assert!(
                !error.contains(&bad),
                "the value must not be echoed: {error}"
            );
        }
    }

    /// The embedded store behind a switch that makes key lookups fail as an outage would.
    struct Outage {
        store: crate::store::embedded::EmbeddedStore,
        down: std::sync::atomic::AtomicBool,
        _dir: tempfile::TempDir,
    }

    #[async_trait::async_trait]
    impl KeyStore for Outage {
        async fn create_key(
            &self,
            key: &ApiKey,
            hash: &str,
            actor: &Actor,
        ) -> Result<(), StoreError> {
            self.store.create_key(key, hash, actor).await
        }
        async fn find_key(&self, hash: &str) -> Result<Option<ApiKey>, StoreError> {
            if self.down.load(Ordering::Relaxed) {
                return Err(StoreError::Unavailable("connection refused".into()));
            }
            self.store.find_key(hash).await
        }
        async fn list_keys(&self) -> Result<Vec<ApiKey>, StoreError> {
            self.store.list_keys().await
        }
        async fn revoke_key(&self, id: Uuid, actor: &Actor) -> Result<ApiKey, StoreError> {
            self.store.revoke_key(id, actor).await
        }
    }

    async fn outage_and_key() -> (Arc<Outage>, ApiKey, String) {
        let dir = tempfile::tempdir().unwrap();
        let store = Arc::new(Outage {
            store: crate::store::embedded::EmbeddedStore::open(dir.path()).unwrap(),
            down: false.into(),
            _dir: dir,
        });
        let secret = generate_secret();
        let key = new_key("robot-1", Role::Robot, &secret);
        store
            .create_key(&key, &hash_secret(&secret), &Actor::cli())
            .await
            .unwrap();
        (store, key, format!("Bearer {secret}"))
    }

    fn settings(recheck_secs: u64, outage_grace_secs: u64) -> AuthSettings {
        AuthSettings {
            recheck_secs,
            outage_grace_secs,
        }
    }

    #[tokio::test]
    async fn a_recently_verified_key_keeps_working_while_the_store_is_down() {
        let (store, key, header) = outage_and_key().await;
        let auth = Authenticator::new(store.clone(), &settings(1, 600));
        assert_eq!(
            auth.authenticate(Some(&header)).await.unwrap().key_id,
            key.id
        );

        store.down.store(true, Ordering::Relaxed);
        tokio::time::sleep(Duration::from_millis(1100)).await;
        // Past the re-check interval: the store is asked, fails, and the cache answers.
        for _ in 0..3 {
            assert_eq!(
                auth.authenticate(Some(&header)).await.unwrap().key_id,
                key.id
            );
        }
        // A key this replica never verified cannot be vouched for.
        let stranger = format!("Bearer {}", generate_secret());
        assert!(matches!(
            auth.authenticate(Some(&stranger)).await,
            Err(AuthError::Store(StoreError::Unavailable(_)))
        ));
    }

    #[tokio::test]
    async fn without_a_grace_period_an_outage_refuses_keys_once_they_need_a_recheck() {
        let (store, _key, header) = outage_and_key().await;
        let auth = Authenticator::new(store.clone(), &settings(1, 0));
        auth.authenticate(Some(&header)).await.unwrap();
        store.down.store(true, Ordering::Relaxed);
        tokio::time::sleep(Duration::from_millis(1100)).await;
        assert!(matches!(
            auth.authenticate(Some(&header)).await,
            Err(AuthError::Store(StoreError::Unavailable(_)))
        ));
    }

    #[tokio::test]
    async fn a_revocation_elsewhere_is_seen_at_the_next_recheck_once_the_store_is_back() {
        let (store, key, header) = outage_and_key().await;
        let auth = Authenticator::new(store.clone(), &settings(1, 600));
        auth.authenticate(Some(&header)).await.unwrap();
        // Revoked "on another replica": this one's cache still vouches for the key.
        store.revoke_key(key.id, &Actor::cli()).await.unwrap();
        assert!(auth.authenticate(Some(&header)).await.is_ok());
        // An outage starts; the key works on from the cache.
        store.down.store(true, Ordering::Relaxed);
        tokio::time::sleep(Duration::from_millis(1100)).await;
        assert!(auth.authenticate(Some(&header)).await.is_ok());
        // The store is back: after the one-second pause between probes, the next use
        // asks it and learns of the revocation.
        store.down.store(false, Ordering::Relaxed);
        tokio::time::sleep(OUTAGE_PROBE + Duration::from_millis(100)).await;
        assert!(matches!(
            auth.authenticate(Some(&header)).await,
            Err(AuthError::Invalid)
        ));
    }
}
