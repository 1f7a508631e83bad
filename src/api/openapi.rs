//! The OpenAPI document, generated from the handlers' annotations. `cpmem openapi`
//! writes it; a test fails when `openapi.yaml` no longer matches.

use utoipa::openapi::security::{Http, HttpAuthScheme, SecurityScheme};
use utoipa::{Modify, OpenApi};

use super::{admin, cps, episodes, health, preload, rewards, runs, study, ticks};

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
        episodes::open_episode, ticks::episode_match, ticks::stateless_match, rewards::report_reward,
        episodes::add_episode_cp, episodes::report_outcome, preload::put_preload, preload::get_preload,
        study::study_rounds, study::import_outcomes,
        runs::create_run, runs::list_runs, runs::get_run, runs::get_plot, runs::cancel_run,
        runs::activate_run, runs::reject_run, runs::get_selection, runs::similar_cps,
        crate::console::count_cps,
    ),
    modifiers(&BearerKeys, &AuthErrors),
    tags(
        (name = "cps", description = "Collaboration patterns"),
        (name = "admin", description = "Audit log, keys, import"),
        (name = "robot", description = "Episodes, tick match, rewards, outcomes, preload pins"),
        (name = "study", description = "Per-round comparison of study conditions"),
        (name = "health", description = "Liveness, readiness, metrics"),
        (name = "training", description = "Training runs, activation, the active selection"),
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

/// Every route behind a key can answer 401 and 403; documented once here rather than on
/// each handler, so no handler can forget them.
struct AuthErrors;

impl Modify for AuthErrors {
    fn modify(&self, openapi: &mut utoipa::openapi::OpenApi) {
        use utoipa::openapi::{ContentBuilder, Ref, ResponseBuilder};
        let error = |description: &str| {
            ResponseBuilder::new()
                .description(description)
                .content(
                    "application/json",
                    ContentBuilder::new()
                        .schema(Some(Ref::from_schema_name("ErrorBody")))
                        .build(),
                )
                .build()
        };
        for item in openapi.paths.paths.values_mut() {
            let operations = [
                &mut item.get,
                &mut item.put,
                &mut item.post,
                &mut item.delete,
                &mut item.patch,
            ];
            for operation in operations.into_iter().flatten() {
                if operation.security.is_none() {
                    continue;
                }
                let responses = &mut operation.responses.responses;
                responses
                    .entry("401".into())
                    .or_insert_with(|| error("No valid API key").into());
                responses
                    .entry("403".into())
                    .or_insert_with(|| error("The key's role may not do this").into());
            }
        }
    }
}

/// The OpenAPI document of every route.
pub fn document() -> utoipa::openapi::OpenApi {
    ApiDoc::openapi()
}

/// The document as YAML, as checked in at `openapi.yaml`.
pub fn yaml() -> String {
    document()
        .to_yaml()
        .expect("the OpenAPI document serializes")
}
