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

/// The answers any route can give, documented once here rather than on each handler so
/// no handler can forget them: 401, 403 and 429 behind a key; 400, 413, 415 and 422 with a
/// JSON body; 422 with parameters; 503 everywhere.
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
                let has_params = operation.parameters.as_ref().is_some_and(|p| !p.is_empty());
                let json_body = matches!(
                    &operation.request_body,
                    Some(utoipa::openapi::RefOr::T(body)) if body.content.contains_key("application/json")
                );
                let responses = &mut operation.responses.responses;
                let mut add = |status: &str, description: &str| {
                    responses
                        .entry(status.into())
                        .or_insert_with(|| error(description).into());
                };
                // Any request can outlast the time limit.
                add(
                    "503",
                    "The store is unreachable or the request timed out; see Retry-After",
                );
                if has_params {
                    add("422", "A bad path or query parameter; `field` names it");
                }
                if json_body {
                    add("400", "The body is not JSON");
                    add("413", "The body is over 1 MiB");
                    add("415", "The body is not application/json");
                    add("422", "Invalid body; `field` names the culprit");
                }
                if operation.security.is_none() {
                    continue;
                }
                add("401", "No valid API key");
                add("403", "The key's role may not do this");
                add(
                    "429",
                    "Over the key's request budget, or too many wrong keys from this address; see Retry-After",
                );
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
