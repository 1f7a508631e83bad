//! API keys: generation, hashing, and the authenticator the HTTP layer asks.
//!
//! Keys are 256-bit random secrets; only their SHA-256 is stored. A fast hash is
//! enough for secrets of that entropy (no password stretching needed), and lookups
//! go by hash, so the secret is never compared or logged in the clear.

use std::collections::HashMap;
use std::sync::{Arc, RwLock};
use std::time::{Duration, Instant};

use base64::Engine;
use base64::engine::general_purpose::URL_SAFE_NO_PAD;
use rand::RngCore;
use sha2::{Digest, Sha256};
use subtle::ConstantTimeEq;
use uuid::Uuid;

use crate::domain::{Actor, Role};
use crate::store::{ApiKey, Store, StoreError};

const KEY_PREFIX: &str = "cpmem_";
/// How long a verified key is trusted without asking the store again; bounds how
/// long a revoked key keeps working on a replica.
const CACHE_TTL: Duration = Duration::from_secs(5);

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

/// Registers `CPMEM_ADMIN_KEY` as a stored admin key unless it already is.
pub async fn ensure_bootstrap_admin(store: &dyn Store, secret: &str) -> Result<(), StoreError> {
    let hash = hash_secret(secret);
    if store.find_key(&hash).await?.is_some() {
        return Ok(());
    }
    let key = new_key("bootstrap-admin", Role::Admin, secret);
    match store.create_key(&key, &hash, &Actor::cli()).await {
        // A revoked bootstrap key stays revoked: the hash is taken.
        Ok(()) | Err(StoreError::Conflict(_)) => Ok(()),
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

/// Verifies bearer keys against the store, with a short-lived cache so the tick
/// path does not ask the store on every request.
pub struct Authenticator {
    store: Arc<dyn Store>,
    cache: RwLock<HashMap<[u8; 32], (Principal, Instant)>>,
}

impl Authenticator {
    pub fn new(store: Arc<dyn Store>) -> Self {
        Self {
            store,
            cache: RwLock::new(HashMap::new()),
        }
    }

    /// `header` is the value of `Authorization`, if any.
    pub async fn authenticate(&self, header: Option<&str>) -> Result<Principal, AuthError> {
        let secret = bearer_secret(header)?;
        let digest: [u8; 32] = Sha256::digest(secret.as_bytes()).into();
        if let Some(principal) = self.cached(&digest) {
            return Ok(principal);
        }
        let key = self
            .store
            .find_key(&hex::encode(digest))
            .await?
            .ok_or(AuthError::Invalid)?;
        let principal = Principal {
            key_id: key.id,
            name: key.name,
            role: key.role,
        };
        if let Ok(mut cache) = self.cache.write() {
            cache.retain(|_, (_, at)| at.elapsed() < CACHE_TTL);
            cache.insert(digest, (principal.clone(), Instant::now()));
        }
        Ok(principal)
    }

    /// The caller, if its key was verified moments ago; never asks the store. This is
    /// what a client address that sent too many wrong keys is still served with.
    pub fn recently_verified(&self, header: Option<&str>) -> Option<Principal> {
        let secret = bearer_secret(header).ok()?;
        self.cached(&Sha256::digest(secret.as_bytes()).into())
    }

    fn cached(&self, digest: &[u8; 32]) -> Option<Principal> {
        let cache = self.cache.read().ok()?;
        // The map finds the entry by hash; the constant-time check guards the final
        // equality so timing says nothing about how much of a digest matched.
        let (stored, (principal, at)) = cache.get_key_value(digest)?;
        (bool::from(stored.ct_eq(digest)) && at.elapsed() < CACHE_TTL).then(|| principal.clone())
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
}
