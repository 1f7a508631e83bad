openapi: 3.1.0
info:
  title: cpmem
  description: 'Episodic team memory for human-robot teams: collaboration patterns (CPs), their review, and what a MATRX robot fetches at episode start and on every tick.'
  license:
    name: MIT OR Apache-2.0
  version: 0.1.0
paths:
  /health:
    get:
      tags:
      - health
      summary: The process is up.
      operationId: health
      responses:
        '200':
          description: Alive
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Health'
  /metrics:
    get:
      tags:
      - health
      summary: Prometheus text exposition.
      operationId: metrics
      responses:
        '200':
          description: Metrics
          content:
            text/plain:
              schema:
                type: string
  /ready:
    get:
      tags:
      - health
      summary: The store answers; a load balancer should send traffic here only then.
      operationId: ready
      responses:
        '200':
          description: Ready
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Health'
        '503':
          description: The store does not answer
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Health'
  /v1/audit:
    get:
      tags:
      - admin
      summary: Who changed what and when, newest first.
      operationId: list_audit
      parameters:
      - name: target
        in: query
        description: Only entries about this target (e.g. a CP id).
        required: false
        schema:
          type: string
      - name: action
        in: query
        description: Only this action, e.g. `cp.disable`.
        required: false
        schema:
          type: string
      - name: cursor
        in: query
        required: false
        schema:
          type: string
      - name: limit
        in: query
        required: false
        schema:
          type: integer
          minimum: 0
      responses:
        '200':
          description: A page of audit entries
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/AuditPage'
        '401':
          description: No valid API key
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '403':
          description: The key's role may not do this
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '422':
          description: Bad cursor or limit
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
      security:
      - api_key:
        - operator
  /v1/cps:
    get:
      tags:
      - cps
      summary: List CPs, oldest first, with filters and cursor pagination.
      operationId: list_cps
      parameters:
      - name: status
        in: query
        description: '`active` or `disabled`.'
        required: false
        schema:
          $ref: '#/components/schemas/Status'
      - name: participant
        in: query
        required: false
        schema:
          type: string
      - name: round
        in: query
        required: false
        schema:
          type: integer
          format: int32
          minimum: 0
      - name: cp_num
        in: query
        required: false
        schema:
          type: integer
          format: int32
          minimum: 0
      - name: q
        in: query
        description: Substring of the name, situation or actions (case and `<>` ignored).
        required: false
        schema:
          type: string
      - name: cursor
        in: query
        description: '`next_cursor` of the previous page.'
        required: false
        schema:
          type: string
      - name: limit
        in: query
        description: Page size, 1..=500 (default 50).
        required: false
        schema:
          type: integer
          minimum: 0
      responses:
        '200':
          description: A page of CPs
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/PatternPage'
        '401':
          description: No valid API key
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '403':
          description: The key's role may not do this
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '422':
          description: Bad filter or cursor
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
      security:
      - api_key:
        - operator
    post:
      tags:
      - cps
      summary: Store a CP (either input shape).
      operationId: create_cp
      requestBody:
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/PatternInputShape'
        required: true
      responses:
        '201':
          description: Stored
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Pattern'
        '400':
          description: Not JSON
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '401':
          description: No valid API key
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '403':
          description: The key's role may not do this
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '409':
          description: cp_num already stored
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '413':
          description: Body over 1 MiB
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '415':
          description: Not application/json
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '422':
          description: Invalid CP; `field` names the culprit
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
      security:
      - api_key:
        - robot
  /v1/cps/{id}:
    get:
      tags:
      - cps
      summary: Read one CP; `ETag` carries its version.
      operationId: get_cp
      parameters:
      - name: id
        in: path
        required: true
        schema:
          type: string
          format: uuid
      responses:
        '200':
          description: The CP
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Pattern'
        '401':
          description: No valid API key
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '403':
          description: The key's role may not do this
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '404':
          description: No such CP
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '422':
          description: Not a UUID
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
      security:
      - api_key:
        - operator
    delete:
      tags:
      - cps
      summary: Delete a CP for good (the audit log keeps that it existed).
      operationId: delete_cp
      parameters:
      - name: id
        in: path
        required: true
        schema:
          type: string
          format: uuid
      responses:
        '204':
          description: Deleted
        '401':
          description: No valid API key
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '403':
          description: The key's role may not do this
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '404':
          description: No such CP
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
      security:
      - api_key:
        - admin
    patch:
      tags:
      - cps
      summary: 'Change fields of a CP; needs `If-Match: <version>`.'
      operationId: patch_cp
      parameters:
      - name: id
        in: path
        required: true
        schema:
          type: string
          format: uuid
      - name: If-Match
        in: header
        description: The version last read
        required: true
        schema:
          type: string
      requestBody:
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/PatternPatch'
        required: true
      responses:
        '200':
          description: Updated
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Pattern'
        '401':
          description: No valid API key
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '403':
          description: The key's role may not do this
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '404':
          description: No such CP
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '412':
          description: Stale version
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '422':
          description: Invalid change
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '428':
          description: If-Match missing
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
      security:
      - api_key:
        - operator
  /v1/cps/{id}/disable:
    post:
      tags:
      - cps
      summary: 'Disable a CP: robots stop getting it; it stays listed with the reason.'
      operationId: disable_cp
      parameters:
      - name: id
        in: path
        required: true
        schema:
          type: string
          format: uuid
      requestBody:
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/StatusChange'
        required: true
      responses:
        '200':
          description: Disabled
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Pattern'
        '401':
          description: No valid API key
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '403':
          description: The key's role may not do this
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '404':
          description: No such CP
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '422':
          description: Reason missing
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
      security:
      - api_key:
        - operator
  /v1/cps/{id}/enable:
    post:
      tags:
      - cps
      summary: Enable a disabled CP again.
      operationId: enable_cp
      parameters:
      - name: id
        in: path
        required: true
        schema:
          type: string
          format: uuid
      requestBody:
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/StatusChange'
        required: true
      responses:
        '200':
          description: Enabled
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Pattern'
        '401':
          description: No valid API key
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '403':
          description: The key's role may not do this
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '404':
          description: No such CP
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '422':
          description: Reason missing
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
      security:
      - api_key:
        - operator
  /v1/import:
    post:
      tags:
      - admin
      summary: |-
        Import CPs in the study format (`raw-data.json`: a JSON list). Idempotent by
        `cp_num`; CPs that cannot be used (no situation, ...) are skipped and named.
      operationId: import
      requestBody:
        content:
          application/json:
            schema:
              type: array
              items:
                $ref: '#/components/schemas/StudyPattern'
        required: true
      responses:
        '200':
          description: What was imported and skipped
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ImportSummary'
        '400':
          description: Not JSON
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '401':
          description: No valid API key
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '403':
          description: The key's role may not do this
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '422':
          description: Not a list of CPs
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
      security:
      - api_key:
        - admin
  /v1/keys:
    get:
      tags:
      - admin
      summary: List API keys (never their secrets).
      operationId: list_keys
      responses:
        '200':
          description: All keys, revoked ones included
          content:
            application/json:
              schema:
                type: array
                items:
                  $ref: '#/components/schemas/ApiKey'
        '401':
          description: No valid API key
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '403':
          description: The key's role may not do this
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
      security:
      - api_key:
        - admin
    post:
      tags:
      - admin
      summary: Create an API key.
      operationId: create_key
      requestBody:
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/NewKey'
        required: true
      responses:
        '201':
          description: Created; the secret is in the body only now
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/CreatedKey'
        '401':
          description: No valid API key
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '403':
          description: The key's role may not do this
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '422':
          description: Bad name or role
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
      security:
      - api_key:
        - admin
  /v1/keys/{id}:
    delete:
      tags:
      - admin
      summary: Revoke an API key.
      operationId: revoke_key
      parameters:
      - name: id
        in: path
        required: true
        schema:
          type: string
          format: uuid
      responses:
        '200':
          description: Revoked
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ApiKey'
        '401':
          description: No valid API key
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '403':
          description: The key's role may not do this
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '404':
          description: No live key with this id
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
      security:
      - api_key:
        - admin
components:
  schemas:
    Action:
      type: object
      description: |-
        What a human or the robot does in one step: an action template such as
        `Pick up <object> in <location>` with the items that fill it.

        `action` may be absent: one study CP has a robot step with only an object and a
        location, and the learning pipeline keeps it as a node, as the paper did.
      properties:
        action:
          type:
          - string
          - 'null'
          example: Pick up <object> in <location>
        actor:
          type:
          - string
          - 'null'
        location:
          type:
          - string
          - 'null'
        object:
          type:
          - string
          - 'null'
      additionalProperties: false
    ApiKey:
      type: object
      description: 'An API key as stored: only the SHA-256 of the secret is kept.'
      required:
      - id
      - name
      - role
      - prefix
      - created_at
      properties:
        created_at:
          type: string
          format: date-time
        id:
          type: string
          format: uuid
        name:
          type: string
        prefix:
          type: string
          description: The first characters of the key, to recognise it in listings.
        revoked_at:
          type:
          - string
          - 'null'
          format: date-time
        role:
          $ref: '#/components/schemas/Role'
    AuditEntry:
      type: object
      required:
      - id
      - at
      - actor
      - role
      - action
      - target
      - detail
      properties:
        action:
          type: string
          description: What was done, e.g. `cp.create`, `cp.disable`, `key.revoke`.
        actor:
          type: string
        after_version:
          type:
          - integer
          - 'null'
          format: int64
          minimum: 0
        at:
          type: string
          format: date-time
        before_version:
          type:
          - integer
          - 'null'
          format: int64
          minimum: 0
        detail:
          type: object
          description: Action-specific facts, e.g. a disable reason.
        id:
          type: string
          format: uuid
        role:
          $ref: '#/components/schemas/Role'
        target:
          type: string
          description: What it was done to (a CP id, a key id, ...).
    AuditPage:
      type: object
      description: '`Page<AuditEntry>` as OpenAPI sees it.'
      required:
      - items
      properties:
        items:
          type: array
          items:
            $ref: '#/components/schemas/AuditEntry'
        next_cursor:
          type:
          - string
          - 'null'
    Condition:
      type: object
      description: |-
        One thing that must hold: any of an object, a location and an actor.
        In the situation all conditions must hold for the CP to apply.
      properties:
        actor:
          type:
          - string
          - 'null'
          example: Human
        location:
          type:
          - string
          - 'null'
          example: Top of rock pile
        object:
          type:
          - string
          - 'null'
          example: Large rock
      additionalProperties: false
    CreatedKey:
      type: object
      required:
      - key
      - secret
      properties:
        key:
          $ref: '#/components/schemas/ApiKey'
        secret:
          type: string
          description: The secret, shown this once; only its hash is stored.
    ErrorBody:
      type: object
      required:
      - error
      properties:
        error:
          $ref: '#/components/schemas/ErrorDetail'
    ErrorDetail:
      type: object
      required:
      - code
      - message
      properties:
        code:
          type: string
          description: 'Stable, machine-readable: `invalid_json`, `validation_failed`, `not_found`, ...'
        field:
          type:
          - string
          - 'null'
          description: The JSON path of the offending field, when one is to blame.
        message:
          type: string
    Health:
      type: object
      required:
      - status
      properties:
        reason:
          type:
          - string
          - 'null'
        status:
          type: string
          description: '`ok`, `ready` or `unavailable`.'
        store:
          type:
          - string
          - 'null'
    ImportSummary:
      type: object
      required:
      - read
      - created
      - already_present
      - skipped
      properties:
        already_present:
          type: integer
          description: Valid CPs whose `cp_num` was already stored (a re-import).
          minimum: 0
        created:
          type: integer
          minimum: 0
        read:
          type: integer
          description: CPs read from the file that are valid.
          minimum: 0
        skipped:
          type: array
          items:
            $ref: '#/components/schemas/Skipped'
    NewKey:
      type: object
      required:
      - name
      - role
      properties:
        name:
          type: string
        role:
          $ref: '#/components/schemas/Role'
      additionalProperties: false
    Outcome:
      type: object
      description: How the round in which the CP was used ended.
      required:
      - time_elapsed
      - remaining_rocks
      - victim_harm
      - success
      properties:
        remaining_rocks:
          type: integer
          format: int32
          minimum: 0
        success:
          type: boolean
          description: Whether the round was won; the study defines it as no rocks remaining.
        ticks_lasted:
          type: integer
          format: int32
          description: Ticks the CP stayed in use (0 when unknown).
          minimum: 0
        time_elapsed:
          type: integer
          format: int32
          description: Ticks the round took (3000 is the MATRX time-out).
          minimum: 0
        victim_harm:
          type: integer
          format: int32
          minimum: 0
      additionalProperties: false
    Pattern:
      allOf:
      - $ref: '#/components/schemas/PatternContent'
      - type: object
        required:
        - id
        - status
        - version
        - created_at
        - updated_at
        properties:
          created_at:
            type: string
            format: date-time
          episode_id:
            type:
            - string
            - 'null'
            format: uuid
            description: The robot episode the CP was defined in, if any.
          id:
            type: string
            format: uuid
          status:
            $ref: '#/components/schemas/Status'
          status_reason:
            type:
            - string
            - 'null'
            description: Why the CP was last disabled or enabled.
          updated_at:
            type: string
            format: date-time
          version:
            type: integer
            format: int64
            description: Raised by every change; `PATCH` needs it in `If-Match`.
            minimum: 0
      description: 'A stored CP: service identity and status around its content.'
    PatternContent:
      type: object
      description: Everything about a CP that a client supplies (or the importer reads).
      required:
      - name
      - situation
      - situation_flat
      - end_conditions
      - steps
      properties:
        cp_num:
          type:
          - integer
          - 'null'
          format: int32
          description: The source's CP number (the study's `cp_num`), unique when present.
          minimum: 0
        end_conditions:
          type: array
          items:
            $ref: '#/components/schemas/Condition'
        event_time:
          type:
          - string
          - 'null'
          format: date-time
        name:
          type: string
          example: Pick up large rock
        outcome:
          oneOf:
          - $ref: '#/components/schemas/Outcome'
          - type: 'null'
        participant:
          type:
          - string
          - 'null'
          example: '4081'
        round:
          type:
          - integer
          - 'null'
          format: int32
          minimum: 0
        situation:
          type: array
          items:
            $ref: '#/components/schemas/Condition'
        situation_flat:
          $ref: '#/components/schemas/Condition'
          description: |-
            The paper's one-node view of the situation (later items win); the learning
            code embeds it. Derived from `situation`, or from the raw boxes on import.
        steps:
          type: array
          items:
            $ref: '#/components/schemas/Step'
    PatternInput:
      type: object
      description: A CP in the service's model (`POST /v1/cps`).
      required:
      - name
      - situation
      - steps
      properties:
        cp_num:
          type:
          - integer
          - 'null'
          format: int32
          minimum: 0
        end_conditions:
          type: array
          items:
            $ref: '#/components/schemas/Condition'
        event_time:
          type:
          - string
          - 'null'
          format: date-time
        name:
          type: string
        outcome:
          oneOf:
          - $ref: '#/components/schemas/Outcome'
          - type: 'null'
        participant:
          type:
          - string
          - 'null'
        round:
          type:
          - integer
          - 'null'
          format: int32
          minimum: 0
        situation:
          type: array
          items:
            $ref: '#/components/schemas/Condition'
        steps:
          type: array
          items:
            $ref: '#/components/schemas/Step'
      additionalProperties: false
    PatternInputShape:
      oneOf:
      - type: object
        required:
        - Model
        properties:
          Model:
            $ref: '#/components/schemas/PatternInput'
      - type: object
        required:
        - Study
        properties:
          Study:
            $ref: '#/components/schemas/StudyPattern'
      description: A CP in the service's model or in the study/MATRX box format.
    PatternPage:
      type: object
      description: '`Page<Pattern>` as OpenAPI sees it.'
      required:
      - items
      properties:
        items:
          type: array
          items:
            $ref: '#/components/schemas/Pattern'
        next_cursor:
          type:
          - string
          - 'null'
    PatternPatch:
      type: object
      description: |-
        `PATCH /v1/cps/{id}`: the fields present replace the stored ones; `null` clears
        an optional field. Status has its own endpoints.
      properties:
        end_conditions:
          type:
          - array
          - 'null'
          items:
            $ref: '#/components/schemas/Condition'
        event_time:
          type:
          - string
          - 'null'
          format: date-time
        name:
          type:
          - string
          - 'null'
        outcome:
          oneOf:
          - $ref: '#/components/schemas/Outcome'
          - type: 'null'
        participant:
          type:
          - string
          - 'null'
        round:
          type:
          - integer
          - 'null'
          format: int32
          minimum: 0
        situation:
          type:
          - array
          - 'null'
          items:
            $ref: '#/components/schemas/Condition'
        steps:
          type:
          - array
          - 'null'
          items:
            $ref: '#/components/schemas/Step'
      additionalProperties: false
    Role:
      type: string
      description: 'Roles are ordered: each one may do everything the ones below it may.'
      enum:
      - robot
      - operator
      - admin
    Skipped:
      type: object
      description: An element of the file that was not imported, and why.
      required:
      - index
      - field
      - reason
      properties:
        cp_num:
          type:
          - integer
          - 'null'
          format: int64
          minimum: 0
        field:
          type: string
        index:
          type: integer
          description: Position in the file, from 0.
          minimum: 0
        reason:
          type: string
    Status:
      type: string
      enum:
      - active
      - disabled
    StatusChange:
      type: object
      required:
      - reason
      properties:
        reason:
          type: string
          description: Why; kept on the CP and in the audit log.
      additionalProperties: false
    Step:
      type: object
      description: 'Step k of a CP: what the human and what the robot do (either may be absent).'
      properties:
        human:
          oneOf:
          - $ref: '#/components/schemas/Action'
          - type: 'null'
        robot:
          oneOf:
          - $ref: '#/components/schemas/Action'
          - type: 'null'
      additionalProperties: false
    StudyItem:
      type: object
      required:
      - type
      - content
      properties:
        content:
          type: string
        type:
          $ref: '#/components/schemas/StudyItemKind'
      additionalProperties: false
    StudyItemKind:
      type: string
      enum:
      - object
      - location
      - actor
      - action
    StudyPattern:
      type: object
      description: |-
        One CP as the study stored it. `remaining_time` is misnamed in the source: it is
        the time *elapsed* in the round.
      required:
      - cp_name
      - situation
      properties:
        HumanAction:
          type: array
          items:
            type: array
            items:
              $ref: '#/components/schemas/StudyItem'
        RobotAction:
          type: array
          items:
            type: array
            items:
              $ref: '#/components/schemas/StudyItem'
        cp_name:
          type: string
        cp_num:
          type:
          - integer
          - 'null'
          format: int32
          minimum: 0
        participant:
          type:
          - string
          - 'null'
        remaining_rocks:
          type:
          - integer
          - 'null'
          format: int32
          minimum: 0
        remaining_time:
          type:
          - integer
          - 'null'
          format: int32
          minimum: 0
        round_num:
          type:
          - integer
          - 'null'
          format: int32
          minimum: 0
        situation:
          type: array
          items:
            type: array
            items:
              $ref: '#/components/schemas/StudyItem'
        ticks_lasted:
          type:
          - integer
          - 'null'
          format: int32
          minimum: 0
        timestamp:
          type:
          - string
          - 'null'
          description: Local wall-clock time without zone, as the study wrote it.
        unix_timestamp:
          type:
          - integer
          - 'null'
          format: int64
        victim_harm:
          type:
          - integer
          - 'null'
          format: int32
          minimum: 0
      additionalProperties: false
  securitySchemes:
    api_key:
      type: http
      scheme: bearer
      description: 'An API key: `Authorization: Bearer cpmem_...`. Roles: robot < operator < admin.'
tags:
- name: cps
  description: Collaboration patterns
- name: admin
  description: Audit log, keys, import
- name: health
  description: Liveness, readiness, metrics
