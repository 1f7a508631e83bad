//! The OpenAPI document, generated from the handlers' annotations. `cpmem openapi`
//! writes it; a test fails when `openapi.yaml` no longer matches.

use utoipa::openapi::security::{Http, HttpAuthScheme, SecurityScheme};
use utoipa::{Modify, OpenApi};

use super::{admin, cps, health};

#[derive(OpenApi)]
#[openapi(
    info(
        title = "cpmem",
        description = "Episodic team memory for human-robot teams: collaboration patterns (CPs), \
                       their review, and what a MATRX robot fetches at episode start and on every tick.",
        license(name = "MIT OR Apache-2.0"),
    ),
    paths(
        health::health, health::ready, health::metrics,
        cps::create_cp, cps::list_cps, cps::get_cp, cps::patch_cp, cps::disable_cp, cps::enable_cp, cps::delete_cp,
        admin::list_audit, admin::create_key, admin::list_keys, admin::revoke_key, admin::import,
    ),
    modifiers(&BearerKeys),
    tags(
        (name = "cps", description = "Collaboration patterns"),
        (name = "admin", description = "Audit log, keys, import"),
        (name = "health", description = "Liveness, readiness, metrics"),
    )
)]
pub struct ApiDoc;

struct BearerKeys;

impl Modify for BearerKeys {
    fn modify(&self, openapi: &mut utoipa::openapi::OpenApi) {
        let components = openapi.components.get_or_insert_with(Default::default);
        let mut scheme = Http::new(HttpAuthScheme::Bearer);
        scheme.description = Some(
            "An API key: `Authorization: Bearer cpmem_...`. Roles: robot < operator < admin."
                .into(),
        );
        components.add_security_scheme("api_key", SecurityScheme::Http(scheme));
    }
}

/// The document as YAML, as checked in at `openapi.yaml`.
pub fn yaml() -> String {
    ApiDoc::openapi()
        .to_yaml()
        .expect("the OpenAPI document serializes")
}
