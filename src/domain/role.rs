//! Who may do what (ARCHITECTURE.md, "Roles").

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

/// Roles are ordered: each one may do everything the ones below it may.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize, ToSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum Role {
    /// Episodes, tick matching, new CPs, outcomes.
    Robot,
    /// Plus review, edit, disable, pin, activate, audit.
    Operator,
    /// Plus keys, training, import, migrations.
    Admin,
}

impl Role {
    pub fn as_str(self) -> &'static str {
        match self {
            Role::Robot => "robot",
            Role::Operator => "operator",
            Role::Admin => "admin",
        }
    }

    pub fn parse(raw: &str) -> Option<Self> {
        match raw {
            "robot" => Some(Role::Robot),
            "operator" => Some(Role::Operator),
            "admin" => Some(Role::Admin),
            _ => None,
        }
    }

    /// Whether this role includes the rights of `required`.
    pub fn allows(self, required: Role) -> bool {
        self >= required
    }
}

impl std::fmt::Display for Role {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// Whoever makes a change: recorded in the audit log with every write.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Actor {
    /// The API key's name (never the key itself), or `cli` for local commands.
    pub name: String,
    pub role: Role,
}

impl Actor {
    /// Local administrative commands run by whoever owns the data directory.
    pub fn cli() -> Self {
        Self {
            name: "cli".to_owned(),
            role: Role::Admin,
        }
    }

    /// The service acting on its own behalf (automatic activation, the schedule).
    pub fn system(name: &str) -> Self {
        Self {
            name: name.to_owned(),
            role: Role::Admin,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn roles_are_ordered() {
        assert!(Role::Admin.allows(Role::Operator));
        assert!(Role::Operator.allows(Role::Robot));
        assert!(!Role::Robot.allows(Role::Operator));
        assert!(!Role::Operator.allows(Role::Admin));
        for role in [Role::Robot, Role::Operator, Role::Admin] {
            assert_eq!(Role::parse(role.as_str()), Some(role));
        }
        assert_eq!(Role::parse("root"), None);
    }
}
