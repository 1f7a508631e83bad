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
        '503':
          description: The store is unreachable or the request timed out; see Retry-After
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
  /metrics:
    get:
      tags:
      - health
      summary: |-
        Prometheus text exposition. Open to loopback clients by default; others need a key
        of any role (setting `metrics.access`).
      operationId: metrics
      responses:
        '200':
          description: Metrics
          content:
            text/plain:
              schema:
                type: string
        '401':
          description: A key is needed from this address
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '503':
          description: The store is unreachable or the request timed out; see Retry-After
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
  /ready:
    get:
      tags:
      - health
      summary: |-
        The store answers; a load balancer should send traffic here only then. Why it does
        not is said in full to an operator's key; anonymous callers read `unreachable`.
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
      - name: actor
        in: query
        description: Only what this key (by name) did.
        required: false
        schema:
          type: string
      - name: from
        in: query
        description: Entries at or after this instant (RFC 3339).
        required: false
        schema:
          type: string
          format: date-time
      - name: to
        in: query
        description: Entries before this instant (RFC 3339); after `from`.
        required: false
        schema:
          type: string
          format: date-time
      - name: cursor
        in: query
        required: false
        schema:
          type: string
      - name: limit
        in: query
        description: Page size, 1..=500 (default 50).
        required: false
        schema:
          type: integer
          maximum: 500
          minimum: 1
      responses:
        '200':
          description: A page of audit entries
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/AuditEntryPage'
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
          description: Bad cursor, limit or time; `field` names it
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '429':
          description: Over the key's request budget, or too many wrong keys from this address; see Retry-After
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '503':
          description: The store is unreachable or the request timed out; see Retry-After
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
        description: '`active`, `disabled` or `pending`.'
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
          maximum: 2147483647
          minimum: 0
      - name: cp_num
        in: query
        required: false
        schema:
          type: integer
          format: int32
          maximum: 2147483647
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
          maximum: 500
          minimum: 1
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
        '429':
          description: Over the key's request budget, or too many wrong keys from this address; see Retry-After
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '503':
          description: The store is unreachable or the request timed out; see Retry-After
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
        '429':
          description: Over the key's request budget, or too many wrong keys from this address; see Retry-After
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '503':
          description: The store is unreachable or the request timed out; see Retry-After
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
      security:
      - api_key:
        - robot
  /v1/cps/count:
    get:
      tags:
      - cps
      summary: How many CPs the `GET /v1/cps` filters match.
      operationId: count_cps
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
          maximum: 2147483647
          minimum: 0
      - name: cp_num
        in: query
        required: false
        schema:
          type: integer
          format: int32
          maximum: 2147483647
          minimum: 0
      - name: q
        in: query
        description: Substring of the name, situation or actions (case and `<>` ignored).
        required: false
        schema:
          type: string
      responses:
        '200':
          description: The number of CPs matching
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/CpCount'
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
          description: Bad filter
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '429':
          description: Over the key's request budget, or too many wrong keys from this address; see Retry-After
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '503':
          description: The store is unreachable or the request timed out; see Retry-After
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
      security:
      - api_key:
        - operator
  /v1/cps/{id}:
    get:
      tags:
      - cps
      summary: |-
        Read one CP; `ETag` carries its version. Robots read the CPs they can match (the
        active ones): a match answer names CPs, and the robot fetches the bodies it lacks.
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
          description: 'No such CP (for a robot key: no such active CP)'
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
        '429':
          description: Over the key's request budget, or too many wrong keys from this address; see Retry-After
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '503':
          description: The store is unreachable or the request timed out; see Retry-After
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
      security:
      - api_key:
        - robot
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
        '422':
          description: A bad path or query parameter; `field` names it
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '429':
          description: Over the key's request budget, or too many wrong keys from this address; see Retry-After
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '503':
          description: The store is unreachable or the request timed out; see Retry-After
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
        description: 'The version last read: `3`, `"3"` or `W/"3"`'
        required: true
        schema:
          type: string
          pattern: ^(W/)?"?[0-9]{1,19}"?$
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
        '400':
          description: The body is not JSON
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
        '413':
          description: The body is over 1 MiB
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '415':
          description: The body is not application/json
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
        '429':
          description: Over the key's request budget, or too many wrong keys from this address; see Retry-After
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '503':
          description: The store is unreachable or the request timed out; see Retry-After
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
        '400':
          description: The body is not JSON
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
        '404':
          description: No such CP
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '413':
          description: The body is over 1 MiB
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '415':
          description: The body is not application/json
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
        '429':
          description: Over the key's request budget, or too many wrong keys from this address; see Retry-After
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '503':
          description: The store is unreachable or the request timed out; see Retry-After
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
        '400':
          description: The body is not JSON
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
        '404':
          description: No such CP
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '413':
          description: The body is over 1 MiB
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '415':
          description: The body is not application/json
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
        '429':
          description: Over the key's request budget, or too many wrong keys from this address; see Retry-After
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '503':
          description: The store is unreachable or the request timed out; see Retry-After
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
      security:
      - api_key:
        - operator
  /v1/cps/{id}/similar:
    get:
      tags:
      - training
      summary: The CPs nearest a CP in the latest succeeded run's graph-embedding space.
      operationId: similar_cps
      parameters:
      - name: id
        in: path
        required: true
        schema:
          type: string
          format: uuid
      - name: k
        in: query
        description: How many neighbours, 1..=50 (default 5).
        required: false
        schema:
          type: integer
          maximum: 50
          minimum: 1
      responses:
        '200':
          description: Nearest CPs, nearest first
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Similar'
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
          description: No run yet, or the CP was not in it
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '422':
          description: A bad path or query parameter; `field` names it
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '429':
          description: Over the key's request budget, or too many wrong keys from this address; see Retry-After
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '503':
          description: The store is unreachable or the request timed out; see Retry-After
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
      security:
      - api_key:
        - operator
  /v1/episodes:
    post:
      tags:
      - robot
      summary: 'Open an episode: the answer carries the memory to preload.'
      operationId: open_episode
      requestBody:
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/OpenEpisode'
        required: true
      responses:
        '201':
          description: Opened
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/OpenedEpisode'
        '400':
          description: The body is not JSON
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
        '413':
          description: The body is over 1 MiB
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '415':
          description: The body is not application/json
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '422':
          description: Bad participant, round or condition
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '429':
          description: Over the key's request budget, or too many wrong keys from this address; see Retry-After
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '503':
          description: The store is unreachable or the request timed out; see Retry-After
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
      security:
      - api_key:
        - robot
  /v1/episodes/{id}/cps:
    post:
      tags:
      - robot
      summary: |-
        Store a CP the human defined during the episode (any input shape, the MATRX
        editor's message too); it is linked to the episode, its participant and round,
        and matches in this episode from the next tick on.
      operationId: add_episode_cp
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
          description: The body is not JSON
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
        '404':
          description: No such episode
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
          description: The body is over 1 MiB
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '415':
          description: The body is not application/json
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '422':
          description: Invalid CP; `field` names the part
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '429':
          description: Over the key's request budget, or too many wrong keys from this address; see Retry-After
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '503':
          description: The store is unreachable or the request timed out; see Retry-After
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
      security:
      - api_key:
        - robot
  /v1/episodes/{id}/match:
    post:
      tags:
      - robot
      summary: |-
        Which CPs of the robot's memory hold in this tick's situation, best first; with
        `executing_cp` whether to go on with it, with `state` which CP to start.
      operationId: episode_match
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
              $ref: '#/components/schemas/EpisodeMatchRequest'
        required: true
      responses:
        '200':
          description: CPs that hold, best first
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/TickAnswer'
        '400':
          description: The body is not JSON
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
        '404':
          description: No such episode
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '413':
          description: The body is over 1 MiB
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '415':
          description: The body is not application/json
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '422':
          description: Malformed facts, or an `executing_cp` not in the episode's memory; `field` names the culprit
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '429':
          description: Over the key's request budget, or too many wrong keys from this address; see Retry-After
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '503':
          description: The store is unreachable or the request timed out; see Retry-After
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
      security:
      - api_key:
        - robot
  /v1/episodes/{id}/outcome:
    post:
      tags:
      - robot
      summary: Report how the round ended; the episode's CPs get the outcome too.
      operationId: report_outcome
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
              $ref: '#/components/schemas/Outcome'
        required: true
      responses:
        '200':
          description: Recorded
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Episode'
        '400':
          description: The body is not JSON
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
          description: Not the key that opened the episode, nor an operator
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '404':
          description: No such episode
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '409':
          description: The episode already has an outcome
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '413':
          description: The body is over 1 MiB
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '415':
          description: The body is not application/json
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '422':
          description: Bad outcome
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '429':
          description: Over the key's request budget, or too many wrong keys from this address; see Retry-After
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '503':
          description: The store is unreachable or the request timed out; see Retry-After
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
      security:
      - api_key:
        - robot
  /v1/episodes/{id}/reward:
    post:
      tags:
      - robot
      summary: Report a reward for a CP in a state; the statistics serve every episode and robot.
      operationId: report_reward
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
              $ref: '#/components/schemas/RewardReport'
        required: true
      responses:
        '200':
          description: The CP's statistics in this state
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/RewardStats'
        '400':
          description: The body is not JSON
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
          description: Not the key that opened the episode, nor an operator
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '404':
          description: No such episode
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '413':
          description: The body is over 1 MiB
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '415':
          description: The body is not application/json
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '422':
          description: Bad CP, state or reward
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '429':
          description: Over the key's request budget, or too many wrong keys from this address; see Retry-After
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '503':
          description: The store is unreachable or the request timed out; see Retry-After
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
      security:
      - api_key:
        - robot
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
        '413':
          description: The body is over 1 MiB
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '415':
          description: The body is not application/json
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
        '429':
          description: Over the key's request budget, or too many wrong keys from this address; see Retry-After
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '503':
          description: The store is unreachable or the request timed out; see Retry-After
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
      security:
      - api_key:
        - admin
  /v1/import-outcomes:
    post:
      tags:
      - study
      summary: |-
        Import the earlier study's round outcomes (`data_aggregate_complete.csv`) as
        episodes of conditions C1/C2/C3. Idempotent; all rows or none.
      operationId: import_outcomes
      requestBody:
        content:
          text/csv:
            schema:
              type: string
        required: true
      responses:
        '200':
          description: Imported
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/OutcomeImport'
        '400':
          description: Not a CSV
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
        '415':
          description: Not text/csv
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '422':
          description: A column is missing or a value is bad; `field` names the column
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '429':
          description: Over the key's request budget, or too many wrong keys from this address; see Retry-After
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '503':
          description: The store is unreachable or the request timed out; see Retry-After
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
        '429':
          description: Over the key's request budget, or too many wrong keys from this address; see Retry-After
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '503':
          description: The store is unreachable or the request timed out; see Retry-After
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
        '400':
          description: The body is not JSON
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
        '413':
          description: The body is over 1 MiB
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '415':
          description: The body is not application/json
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
        '429':
          description: Over the key's request budget, or too many wrong keys from this address; see Retry-After
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '503':
          description: The store is unreachable or the request timed out; see Retry-After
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
      summary: Revoke an API key. The last live admin key cannot be revoked.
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
        '409':
          description: 'The last live admin key: create another admin key first'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '422':
          description: A bad path or query parameter; `field` names it
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '429':
          description: Over the key's request budget, or too many wrong keys from this address; see Retry-After
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '503':
          description: The store is unreachable or the request timed out; see Retry-After
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
      security:
      - api_key:
        - admin
  /v1/match:
    post:
      tags:
      - robot
      summary: |-
        Which CPs hold in a situation, outside any episode: every active CP, the pinned
        ones first.
      operationId: stateless_match
      requestBody:
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/MatchRequest'
        required: true
      responses:
        '200':
          description: CPs that hold, best first
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/TickAnswer'
        '400':
          description: The body is not JSON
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
        '413':
          description: The body is over 1 MiB
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '415':
          description: The body is not application/json
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '422':
          description: Malformed facts; `field` names the culprit
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '429':
          description: Over the key's request budget, or too many wrong keys from this address; see Retry-After
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '503':
          description: The store is unreachable or the request timed out; see Retry-After
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
      security:
      - api_key:
        - robot
  /v1/preload:
    get:
      tags:
      - robot
      summary: The pinned CPs (as stored; a pinned CP disabled since is not preloaded).
      operationId: get_preload
      responses:
        '200':
          description: The pins
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Preload'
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
        '429':
          description: Over the key's request budget, or too many wrong keys from this address; see Retry-After
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '503':
          description: The store is unreachable or the request timed out; see Retry-After
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
      security:
      - api_key:
        - operator
    put:
      tags:
      - robot
      summary: Pin the CPs robots preload when no training selection is active.
      operationId: put_preload
      requestBody:
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/Preload'
        required: true
      responses:
        '200':
          description: Pinned
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Preload'
        '400':
          description: The body is not JSON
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
        '413':
          description: The body is over 1 MiB
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '415':
          description: The body is not application/json
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '422':
          description: Unknown or disabled CP; `field` names it
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '429':
          description: Over the key's request budget, or too many wrong keys from this address; see Retry-After
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '503':
          description: The store is unreachable or the request timed out; see Retry-After
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
      security:
      - api_key:
        - operator
  /v1/selection:
    get:
      tags:
      - training
      summary: The active selection, which run it came from and who activated it, and the history.
      operationId: get_selection
      responses:
        '200':
          description: Active selection and history
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/SelectionView'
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
        '429':
          description: Over the key's request budget, or too many wrong keys from this address; see Retry-After
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '503':
          description: The store is unreachable or the request timed out; see Retry-After
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
      security:
      - api_key:
        - operator
  /v1/study/rounds:
    get:
      tags:
      - study
      summary: |-
        Per condition and round: n, success rate, and mean/std of time elapsed,
        remaining rocks and victim harm over the episodes with an outcome.
      operationId: study_rounds
      responses:
        '200':
          description: The table, by condition then round
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/StudyRounds'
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
        '429':
          description: Over the key's request budget, or too many wrong keys from this address; see Retry-After
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '503':
          description: The store is unreachable or the request timed out; see Retry-After
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
      security:
      - api_key:
        - operator
  /v1/training-runs:
    get:
      tags:
      - training
      summary: Training runs, newest first.
      operationId: list_runs
      parameters:
      - name: cursor
        in: query
        required: false
        schema:
          type: string
      - name: limit
        in: query
        description: Page size, 1..=500 (default 50).
        required: false
        schema:
          type: integer
          maximum: 500
          minimum: 1
      responses:
        '200':
          description: A page of runs
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/RunPage'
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
          description: A bad path or query parameter; `field` names it
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '429':
          description: Over the key's request budget, or too many wrong keys from this address; see Retry-After
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '503':
          description: The store is unreachable or the request timed out; see Retry-After
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
      security:
      - api_key:
        - operator
    post:
      tags:
      - training
      summary: |-
        Request a training run (optionally with `epochs`, `seed`, `k`, `runs`, `encoder`); it runs in the
        background, one at a time.
      operationId: create_run
      requestBody:
        description: Optional overrides; an empty body trains with the defaults
        content:
          application/json:
            schema:
              oneOf:
              - $ref: '#/components/schemas/RunOverrides'
              - type: 'null'
      responses:
        '202':
          description: Queued
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/RunView'
        '400':
          description: The body is not JSON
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
          description: A run is already queued or running and the service refuses a second
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '413':
          description: The body is over 1 MiB
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '415':
          description: The body is not application/json
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '422':
          description: Bad override
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '429':
          description: Over the key's request budget, or too many wrong keys from this address; see Retry-After
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '503':
          description: Training cannot run here (e.g. no encoder model)
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
      security:
      - api_key:
        - operator
  /v1/training-runs/{id}:
    get:
      tags:
      - training
      summary: |-
        One run: status, progress (phase, epoch, loss, accuracy), timings, and when done its
        clusters, selection and plots.
      operationId: get_run
      parameters:
      - name: id
        in: path
        required: true
        schema:
          type: string
          format: uuid
      responses:
        '200':
          description: The run
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/RunView'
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
          description: No such run
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '422':
          description: A bad path or query parameter; `field` names it
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '429':
          description: Over the key's request budget, or too many wrong keys from this address; see Retry-After
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '503':
          description: The store is unreachable or the request timed out; see Retry-After
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
      security:
      - api_key:
        - operator
  /v1/training-runs/{id}/activate:
    post:
      tags:
      - training
      summary: Make a succeeded run's selection the one new episodes preload.
      operationId: activate_run
      parameters:
      - name: id
        in: path
        required: true
        schema:
          type: string
          format: uuid
      responses:
        '200':
          description: Active
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Activation'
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
          description: No such run
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '409':
          description: Not succeeded, rejected, or its CP was disabled meanwhile
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '422':
          description: A bad path or query parameter; `field` names it
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '429':
          description: Over the key's request budget, or too many wrong keys from this address; see Retry-After
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '503':
          description: The store is unreachable or the request timed out; see Retry-After
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
      security:
      - api_key:
        - operator
  /v1/training-runs/{id}/cancel:
    post:
      tags:
      - training
      summary: Cancel a queued or running run; a running one stops within an epoch and activates nothing.
      operationId: cancel_run
      parameters:
      - name: id
        in: path
        required: true
        schema:
          type: string
          format: uuid
      responses:
        '202':
          description: Cancelled, or asked to stop
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/RunView'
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
          description: No such run
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '409':
          description: The run has already finished
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '422':
          description: A bad path or query parameter; `field` names it
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '429':
          description: Over the key's request budget, or too many wrong keys from this address; see Retry-After
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '503':
          description: The store is unreachable or the request timed out; see Retry-After
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
      security:
      - api_key:
        - operator
  /v1/training-runs/{id}/plots/{name}:
    get:
      tags:
      - training
      summary: |-
        A succeeded run's plot: `loss.svg` (loss and accuracy per epoch) or `clusters.svg`
        (t-SNE of the graph embeddings by cluster, the selected CP marked).
      operationId: get_plot
      parameters:
      - name: id
        in: path
        required: true
        schema:
          type: string
          format: uuid
      - name: name
        in: path
        description: '`loss.svg` or `clusters.svg`'
        required: true
        schema:
          type: string
      responses:
        '200':
          description: SVG
          content:
            image/svg+xml:
              schema:
                type: string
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
          description: No such run or plot
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '422':
          description: A bad path or query parameter; `field` names it
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '429':
          description: Over the key's request budget, or too many wrong keys from this address; see Retry-After
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '503':
          description: The store is unreachable or the request timed out; see Retry-After
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
      security:
      - api_key:
        - operator
  /v1/training-runs/{id}/reject:
    post:
      tags:
      - training
      summary: Turn down a succeeded run's selection, with a reason.
      operationId: reject_run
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
              $ref: '#/components/schemas/Rejection'
        required: true
      responses:
        '200':
          description: Rejected
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/RunView'
        '400':
          description: The body is not JSON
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
        '404':
          description: No such run
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '409':
          description: Not succeeded, or it is the active selection
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '413':
          description: The body is over 1 MiB
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '415':
          description: The body is not application/json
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
        '429':
          description: Over the key's request budget, or too many wrong keys from this address; see Retry-After
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '503':
          description: The store is unreachable or the request timed out; see Retry-After
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
      security:
      - api_key:
        - operator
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
          oneOf:
          - $ref: '#/components/schemas/Text'
          - type: 'null'
        actor:
          oneOf:
          - $ref: '#/components/schemas/Text'
          - type: 'null'
        location:
          oneOf:
          - $ref: '#/components/schemas/Text'
          - type: 'null'
        object:
          oneOf:
          - $ref: '#/components/schemas/Text'
          - type: 'null'
      additionalProperties: false
    Activation:
      type: object
      description: 'The selection robots get: which run it came from and who made it active.'
      required:
      - id
      - run_id
      - cps
      - activated_by
      - activated_at
      properties:
        activated_at:
          type: string
          format: date-time
        activated_by:
          type: string
          description: '`auto` or the operator who approved it.'
        cps:
          type: array
          items:
            type: string
            format: uuid
        deactivated_at:
          type:
          - string
          - 'null'
          format: date-time
          description: When a later activation replaced it (history entries only).
        id:
          type: string
          format: uuid
        run_id:
          type: string
          format: uuid
        selected:
          type:
          - object
          - 'null'
          description: The run's `selected` document (cluster, rule, ...).
    AgentState:
      type: object
      description: The agent's small state, the key of the reward statistics.
      required:
      - progress_quartile
      - contributed_more
      - human_standing_still
      properties:
        contributed_more:
          $ref: '#/components/schemas/Contributor'
        human_standing_still:
          type: boolean
        progress_quartile:
          type: integer
          format: int32
          description: Progress quartile of the task, 1..=4.
          maximum: 4
          minimum: 1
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
    AuditEntryPage:
      type: object
      description: A page of `AuditEntry`, in cursor order.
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
          description: Pass as `cursor` to get the next page; `null` on the last page.
    Condition:
      type: object
      description: |-
        One thing that must hold: any of an object, a location and an actor.
        In the situation all conditions must hold for the CP to apply.
      properties:
        actor:
          oneOf:
          - $ref: '#/components/schemas/Text'
          - type: 'null'
        location:
          oneOf:
          - $ref: '#/components/schemas/Text'
          - type: 'null'
        object:
          oneOf:
          - $ref: '#/components/schemas/Text'
          - type: 'null'
      additionalProperties: false
    ConditionTruth:
      type: object
      required:
      - condition
      properties:
        condition:
          $ref: '#/components/schemas/Condition'
        fact:
          type:
          - integer
          - 'null'
          description: 'Index of the first fact that satisfied the condition; `null`: none did.'
          minimum: 0
    Contributor:
      type: string
      description: Who has contributed more to the task so far.
      enum:
      - human
      - robot
      - equal
    CpCount:
      type: object
      required:
      - count
      properties:
        count:
          type: integer
          format: int64
          minimum: 0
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
    EditorMessage:
      type: object
      description: |-
        `{"name", "situation", "actionA", "actionB", "postsitu", "html_content"}`: one HTML
        string per box; `actionA` holds the human's steps, `actionB` the robot's, `postsitu`
        the end situation. `html_content` is the GUI's own copy of the boxes, not read.
      required:
      - name
      - situation
      properties:
        actionA:
          type: array
          items:
            type: string
        actionB:
          type: array
          items:
            type: string
        html_content:
          type:
          - string
          - 'null'
        name:
          $ref: '#/components/schemas/Text'
        postsitu:
          type: array
          items:
            type: string
        situation:
          type: array
          items:
            type: string
          minItems: 1
      additionalProperties: false
    Encoder:
      type: string
      description: The sentence encoder that turns node text into the RGCN's input features.
      enum:
      - minilm
      - mpnet
    Episode:
      type: object
      required:
      - id
      - participant
      - round
      - source
      - preload
      - preload_source
      - created_at
      properties:
        condition:
          type:
          - string
          - 'null'
          description: Study condition, e.g. `memory`, `control`, or `C1`..`C3` for imported rounds.
        created_at:
          type: string
          format: date-time
        id:
          type: string
          format: uuid
        opened_by:
          type:
          - string
          - 'null'
          format: uuid
          description: |-
            The API key that opened it; only that key (or an operator) reports its rewards
            and outcome. `null` for imported rounds.
        outcome:
          oneOf:
          - $ref: '#/components/schemas/EpisodeOutcome'
          - type: 'null'
        outcome_at:
          type:
          - string
          - 'null'
          format: date-time
        participant:
          type: string
        preload:
          type: array
          items:
            type: string
            format: uuid
          description: The CPs handed to the robot at the start.
        preload_source:
          $ref: '#/components/schemas/PreloadSource'
        round:
          type: integer
          format: int32
          minimum: 0
        selection_id:
          type:
          - string
          - 'null'
          format: uuid
          description: The selection the preload came from, if any.
        source:
          type: string
          description: '`robot` (opened by a robot) or `import` (an earlier study''s round).'
    EpisodeMatchRequest:
      type: object
      description: 'A tick inside an episode: may carry what the agent executes and its state.'
      required:
      - facts
      properties:
        executing_cp:
          type:
          - string
          - 'null'
          description: |-
            The CP the agent is executing, by id, cp_num or name: the answer says `continue`
            or `stop` (with `stop_reason`).
          example: Rock to the right
        explain:
          type: boolean
        facts:
          type: array
          items:
            $ref: '#/components/schemas/FactInput'
        include:
          type: array
          items:
            $ref: '#/components/schemas/Include'
        limit:
          type:
          - integer
          - 'null'
          maximum: 100000
          minimum: 1
        scope:
          $ref: '#/components/schemas/Scope'
          description: '`memory` (default): the preload and the team''s own CPs; `all`: every active CP.'
        state:
          oneOf:
          - $ref: '#/components/schemas/AgentState'
            description: The agent's state; with it (and no `executing_cp`) the answer says what to start.
          - type: 'null'
      additionalProperties: false
    EpisodeOutcome:
      type: object
      description: How an episode's round ended; imported rounds may miss values (`NA`).
      properties:
        remaining_rocks:
          type:
          - integer
          - 'null'
          format: int32
          minimum: 0
        success:
          type:
          - boolean
          - 'null'
        time_elapsed:
          type:
          - integer
          - 'null'
          format: int32
          minimum: 0
        victim_harm:
          type:
          - integer
          - 'null'
          format: int32
          minimum: 0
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
          description: |-
            Stable, machine-readable: `invalid_json`, `validation_failed`, `not_found`, ...;
            `unavailable` (503: nothing was written, retry after `Retry-After`) and
            `outcome_unknown` (503: a write may or may not have been applied; read it back first).
        field:
          type:
          - string
          - 'null'
          description: The JSON path of the offending field, when one is to blame.
        message:
          type: string
    FactInput:
      type: object
      description: 'One observed thing, e.g. `{"object": "Large rock", "location": ["Top of rock pile", "Rock pile"]}`.'
      properties:
        actor:
          $ref: '#/components/schemas/Term'
        location:
          $ref: '#/components/schemas/LocationInput'
        object:
          $ref: '#/components/schemas/Term'
      additionalProperties: false
      minProperties: 1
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
    Include:
      type: string
      description: What a match may add to each CP it lists.
      enum:
      - cp
    Key:
      type: string
      description: Which key of a fact a term came in.
      enum:
      - object
      - location
      - actor
    LocationInput:
      oneOf:
      - type: string
        description: 'A term as the robot observes it: 1 to 200 characters with something besides spaces, `<` and `>`, and no control characters; compared normalised.'
        maxLength: 200
        minLength: 1
        pattern: ^[^\u0000-\u001F\u007F-\u009F]*[^<>\u0000-\u0020\u007F-\u00A0\u1680\u2000-\u200A\u2028\u2029\u202F\u205F\u3000][^\u0000-\u001F\u007F-\u009F]*$
      - type: array
        items:
          type: string
          description: 'A term as the robot observes it: 1 to 200 characters with something besides spaces, `<` and `>`, and no control characters; compared normalised.'
          maxLength: 200
          minLength: 1
          pattern: ^[^\u0000-\u001F\u007F-\u009F]*[^<>\u0000-\u0020\u007F-\u00A0\u1680\u2000-\u200A\u2028\u2029\u202F\u205F\u3000][^\u0000-\u001F\u007F-\u009F]*$
        maxItems: 32
    MatchItem:
      type: object
      description: 'One CP that holds, compact: the robot has the bodies of its memory already.'
      required:
      - id
      - name
      - score
      - source
      - end_conditions_hold
      properties:
        conditions:
          type:
          - array
          - 'null'
          items:
            $ref: '#/components/schemas/ConditionTruth'
          description: 'With `explain`: per condition, the fact that satisfied it.'
        cp:
          oneOf:
          - $ref: '#/components/schemas/Pattern'
            description: 'With `include: ["cp"]`: the CP in full.'
          - type: 'null'
        cp_num:
          type:
          - integer
          - 'null'
          format: int32
          minimum: 0
        end_conditions_hold:
          type: boolean
        id:
          type: string
          format: uuid
        name:
          type: string
        score:
          type: number
          format: double
          description: |-
            Ordering key, higher first: the preload, then the team's own CPs, then success,
            then fewer remaining rocks, then more conditions.
        source:
          $ref: '#/components/schemas/Source'
    MatchRequest:
      type: object
      description: One tick's observations, outside any episode.
      required:
      - facts
      properties:
        explain:
          type: boolean
          description: Add a per-condition truth table to each match, and `near_misses`.
        facts:
          type: array
          items:
            $ref: '#/components/schemas/FactInput'
        include:
          type: array
          items:
            $ref: '#/components/schemas/Include'
          description: '`["cp"]`: each match carries its CP in full.'
        limit:
          type:
          - integer
          - 'null'
          description: Most matches to return, 1..=100000 (default 100); `total` counts them all.
          maximum: 100000
          minimum: 1
      additionalProperties: false
    NearMiss:
      type: object
      required:
      - cp_id
      - name
      - conditions
      properties:
        conditions:
          type: array
          items:
            $ref: '#/components/schemas/ConditionTruth'
        cp_id:
          type: string
          format: uuid
        name:
          type: string
    Neighbour:
      type: object
      required:
      - cp
      - name
      - cluster
      - distance
      properties:
        cluster:
          type: integer
          format: int32
          minimum: 0
        cp:
          type: string
          format: uuid
        distance:
          type: number
          format: float
          description: Euclidean distance of the graph embeddings.
        name:
          type: string
    NewKey:
      type: object
      required:
      - name
      - role
      properties:
        name:
          $ref: '#/components/schemas/Text'
        role:
          $ref: '#/components/schemas/Role'
      additionalProperties: false
    OpenEpisode:
      type: object
      required:
      - participant
      - round
      properties:
        condition:
          oneOf:
          - $ref: '#/components/schemas/Text'
            description: Study condition, e.g. `memory` or `control` (`control` gets no memory).
          - type: 'null'
        participant:
          $ref: '#/components/schemas/ParticipantInput'
          description: The participant, as text or as the number MATRX sends.
        round:
          type: integer
          format: int32
          description: Round number, from 1.
          maximum: 2147483647
          minimum: 1
      additionalProperties: false
    OpenedEpisode:
      type: object
      required:
      - id
      - participant
      - round
      - preload
      - selection
      properties:
        condition:
          type:
          - string
          - 'null'
        id:
          type: string
          format: uuid
        participant:
          type: string
        preload:
          type: array
          items:
            $ref: '#/components/schemas/Pattern'
          description: 'The memory to preload: each CP in full.'
        round:
          type: integer
          format: int32
          minimum: 0
        selection:
          $ref: '#/components/schemas/SelectionInfo'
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
    OutcomeImport:
      type: object
      required:
      - read
      - created
      - already_present
      - missing_values
      properties:
        already_present:
          type: integer
          description: Rounds already imported before.
          minimum: 0
        created:
          type: integer
          minimum: 0
        missing_values:
          type: integer
          description: '`NA` values among the imported columns (stored as missing).'
          minimum: 0
        read:
          type: integer
          description: Rows read from the CSV.
          minimum: 0
    ParticipantInput:
      oneOf:
      - $ref: '#/components/schemas/Text'
      - type: integer
        format: int32
        minimum: 0
      description: A participant number arrives as a JSON number from MATRX and as text elsewhere.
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
          maximum: 2147483647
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
          $ref: '#/components/schemas/Text'
        outcome:
          oneOf:
          - $ref: '#/components/schemas/Outcome'
          - type: 'null'
        participant:
          oneOf:
          - $ref: '#/components/schemas/Text'
          - type: 'null'
        round:
          type:
          - integer
          - 'null'
          format: int32
          maximum: 2147483647
          minimum: 1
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
          maximum: 2147483647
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
          $ref: '#/components/schemas/Text'
        outcome:
          oneOf:
          - $ref: '#/components/schemas/Outcome'
          - type: 'null'
        participant:
          oneOf:
          - $ref: '#/components/schemas/Text'
          - type: 'null'
        round:
          type:
          - integer
          - 'null'
          format: int32
          maximum: 2147483647
          minimum: 1
        situation:
          type: array
          items:
            $ref: '#/components/schemas/Condition'
          minItems: 1
        steps:
          type: array
          items:
            $ref: '#/components/schemas/Step'
      additionalProperties: false
    PatternInputShape:
      oneOf:
      - $ref: '#/components/schemas/PatternInput'
      - $ref: '#/components/schemas/StudyPattern'
      - $ref: '#/components/schemas/EditorMessage'
      description: |-
        A CP in the service's model, the study's box format, or the MATRX editor's message,
        sent as it is (told apart by each format's own keys).
    PatternPage:
      type: object
      description: A page of `Pattern`, in cursor order.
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
          description: Pass as `cursor` to get the next page; `null` on the last page.
    PatternPatch:
      type: object
      description: |-
        `PATCH /v1/cps/{id}`: the fields present replace the stored ones; `null` clears
        an optional field. Status has its own endpoints.
      properties:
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
          $ref: '#/components/schemas/Text'
        outcome:
          oneOf:
          - $ref: '#/components/schemas/Outcome'
          - type: 'null'
        participant:
          oneOf:
          - $ref: '#/components/schemas/Text'
          - type: 'null'
        round:
          type:
          - integer
          - 'null'
          format: int32
          maximum: 2147483647
          minimum: 1
        situation:
          type: array
          items:
            $ref: '#/components/schemas/Condition'
          minItems: 1
        steps:
          type: array
          items:
            $ref: '#/components/schemas/Step'
      additionalProperties: false
    Preload:
      type: object
      required:
      - cps
      properties:
        cps:
          type: array
          items:
            type: string
            format: uuid
          description: CP ids, in order; each must be an active CP.
      additionalProperties: false
    PreloadSource:
      type: string
      description: Where an episode's preload came from.
      enum:
      - selection
      - pin
      - control
      - none
    Rejection:
      type: object
      required:
      - reason
      properties:
        reason:
          $ref: '#/components/schemas/Text'
      additionalProperties: false
    Review:
      type: object
      description: An operator's verdict on a succeeded run's selection.
      required:
      - decision
      - by
      - at
      properties:
        at:
          type: string
          format: date-time
        by:
          type: string
        decision:
          $ref: '#/components/schemas/ReviewDecision'
        reason:
          type:
          - string
          - 'null'
    ReviewDecision:
      type: string
      enum:
      - activated
      - rejected
    RewardReport:
      type: object
      required:
      - cp
      - state
      - reward
      properties:
        cp:
          type: string
          description: The CP, by id, cp_num or its name in the episode's memory.
          example: Rock to the right
        reward:
          type: number
          format: double
          description: Any finite number; higher is better.
        state:
          $ref: '#/components/schemas/AgentState'
      additionalProperties: false
    RewardStats:
      type: object
      required:
      - cp
      - state
      - n
      - mean
      properties:
        cp:
          type: string
          format: uuid
        mean:
          type: number
          format: double
        n:
          type: integer
          format: int64
          minimum: 0
        state:
          type: string
    Role:
      type: string
      description: 'Roles are ordered: each one may do everything the ones below it may.'
      enum:
      - robot
      - operator
      - admin
    RoundRow:
      type: object
      required:
      - condition
      - round
      - n
      - success_missing
      - time_elapsed
      - remaining_rocks
      - victim_harm
      properties:
        condition:
          type: string
        n:
          type: integer
          description: Episodes with an outcome in this condition and round.
          minimum: 0
        remaining_rocks:
          $ref: '#/components/schemas/Summary'
        round:
          type: integer
          format: int32
          minimum: 0
        success_missing:
          type: integer
          description: Episodes whose success is missing (`NA`), left out of the rate.
          minimum: 0
        success_rate:
          type:
          - number
          - 'null'
          format: double
          description: Wins over the episodes whose success is known; `null` when none is.
        time_elapsed:
          $ref: '#/components/schemas/Summary'
        victim_harm:
          $ref: '#/components/schemas/Summary'
    RunOverrides:
      type: object
      description: What a request may change about the recipe; the rest is the recipe's (ARCHITECTURE.md, "Learning").
      properties:
        encoder:
          oneOf:
          - $ref: '#/components/schemas/Encoder'
            description: Sentence encoder (default the `training.encoder` setting, `minilm`).
          - type: 'null'
        epochs:
          type:
          - integer
          - 'null'
          format: int32
          description: Epochs per training, 1..=100000 (default 2000).
          maximum: 100000
          minimum: 1
        k:
          type:
          - integer
          - 'null'
          format: int32
          description: Clusters, 2..=50 (default 5).
          maximum: 50
          minimum: 2
        runs:
          type:
          - integer
          - 'null'
          format: int32
          description: Seeded trainings whose picks make the consensus, 1..=20 (default 5).
          maximum: 20
          minimum: 1
        seed:
          type:
          - integer
          - 'null'
          format: int64
          description: Base seed (default 0); the consensus runs derive theirs from it.
          maximum: 9223372036854775807
          minimum: 0
      additionalProperties: false
    RunPage:
      type: object
      required:
      - items
      properties:
        items:
          type: array
          items:
            $ref: '#/components/schemas/RunView'
        next_cursor:
          type:
          - string
          - 'null'
    RunPhase:
      type: string
      description: The step a run is at. A finished run ends at `done`, `failed` or `cancelled`.
      enum:
      - queued
      - loading
      - embedding
      - training
      - selecting
      - done
      - failed
      - cancelled
    RunProgress:
      type: object
      description: Where a run is; updated as it goes.
      required:
      - phase
      - training
      - trainings
      - epoch
      - epochs
      properties:
        accuracy:
          type:
          - number
          - 'null'
          format: float
        epoch:
          type: integer
          format: int32
          minimum: 0
        epochs:
          type: integer
          format: int32
          minimum: 0
        loss:
          type:
          - number
          - 'null'
          format: float
        phase:
          $ref: '#/components/schemas/RunPhase'
        training:
          type: integer
          format: int32
          description: Which of the consensus trainings is running (from 1).
          minimum: 0
        trainings:
          type: integer
          format: int32
          minimum: 0
    RunStatus:
      type: string
      enum:
      - queued
      - running
      - succeeded
      - failed
      - cancelled
    RunView:
      allOf:
      - $ref: '#/components/schemas/TrainingRun'
      - type: object
        required:
        - plots
        properties:
          plots:
            type: object
            description: '`name -> URL` of the run''s SVG plots, once it succeeded.'
            additionalProperties:
              type: string
            propertyNames:
              type: string
      description: 'A run as the API shows it: the stored run, its freshest progress, links to its plots.'
    Scope:
      type: string
      description: Which CPs a tick is matched against.
      enum:
      - memory
      - all
    SelectionInfo:
      type: object
      required:
      - source
      properties:
        run_id:
          type:
          - string
          - 'null'
        selection_id:
          type:
          - string
          - 'null'
          format: uuid
        source:
          $ref: '#/components/schemas/PreloadSource'
          description: |-
            `selection` (a training run's active selection), `pin` (the operator's
            pins), `control` or `none`.
    SelectionView:
      type: object
      required:
      - history
      properties:
        active:
          oneOf:
          - $ref: '#/components/schemas/Activation'
            description: What new episodes preload now; `null` until a run is activated.
          - type: 'null'
        history:
          type: array
          items:
            $ref: '#/components/schemas/Activation'
          description: Every activation, newest first.
    Similar:
      type: object
      required:
      - cp
      - run_id
      - cluster
      - neighbours
      properties:
        cluster:
          type: integer
          format: int32
          minimum: 0
        cp:
          type: string
          format: uuid
        neighbours:
          type: array
          items:
            $ref: '#/components/schemas/Neighbour'
        run_id:
          type: string
          format: uuid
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
    Source:
      type: string
      description: Where a matching CP comes from, seen from the robot asking.
      enum:
      - preload
      - own
      - other
    Status:
      type: string
      enum:
      - active
      - disabled
      - pending
    StatusChange:
      type: object
      required:
      - reason
      properties:
        reason:
          $ref: '#/components/schemas/Text'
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
    StopReason:
      type: string
      description: Why a running CP must stop (the study's rule).
      enum:
      - end_conditions_hold
      - start_conditions_no_longer_hold
      - disabled
      - deleted
    StudyItem:
      type: object
      required:
      - type
      - content
      properties:
        content:
          $ref: '#/components/schemas/Text'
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
          $ref: '#/components/schemas/Text'
        cp_num:
          type:
          - integer
          - 'null'
          format: int32
          maximum: 2147483647
          minimum: 0
        end_situation:
          type: array
          items:
            type: array
            items:
              $ref: '#/components/schemas/StudyItem'
          description: |-
            The end situation (the editor's `postsitu`): boxes as in `situation`; when they
            all hold the robot stops the CP. The study's export has none.
        participant:
          oneOf:
          - $ref: '#/components/schemas/Text'
          - type: 'null'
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
          maximum: 2147483647
          minimum: 1
        situation:
          type: array
          items:
            type: array
            items:
              $ref: '#/components/schemas/StudyItem'
          minItems: 1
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
    StudyRounds:
      type: object
      required:
      - rounds
      properties:
        rounds:
          type: array
          items:
            $ref: '#/components/schemas/RoundRow'
    Summary:
      type: object
      description: |-
        Mean and sample standard deviation (n − 1, as a spreadsheet's STDEV) of the
        values present; `missing` counts the `NA`s left out.
      required:
      - n
      - missing
      properties:
        mean:
          type:
          - number
          - 'null'
          format: double
        missing:
          type: integer
          minimum: 0
        n:
          type: integer
          minimum: 0
        std:
          type:
          - number
          - 'null'
          format: double
    Term:
      type: string
      description: 'A term as the robot observes it: 1 to 200 characters with something besides spaces, `<` and `>`, and no control characters; compared normalised.'
      maxLength: 200
      minLength: 1
      pattern: ^[^\u0000-\u001F\u007F-\u009F]*[^<>\u0000-\u0020\u007F-\u00A0\u1680\u2000-\u200A\u2028\u2029\u202F\u205F\u3000][^\u0000-\u001F\u007F-\u009F]*$
    Text:
      type: string
      description: 'Free text: 1 to 200 characters, not all of them spaces, and no control characters; leading and trailing spaces are dropped.'
      maxLength: 200
      minLength: 1
      pattern: ^[^\u0000-\u001F\u007F-\u009F]*[^\u0000-\u0020\u007F-\u00A0\u1680\u2000-\u200A\u2028\u2029\u202F\u205F\u3000][^\u0000-\u001F\u007F-\u009F]*$
    TickAnswer:
      type: object
      description: The answer to a tick.
      required:
      - matches
      - total
      - index_seq
      - scope
      - unknown
      properties:
        decision:
          type:
          - string
          - 'null'
          description: 'With `executing_cp`: `continue` or `stop`; with `state`: `start <id>` or `none`.'
        decision_scores:
          type:
          - array
          - 'null'
          items:
            $ref: '#/components/schemas/UcbScore'
          description: 'With `state`: n, mean and UCB of the first `limit` candidates, in match order.'
        index_seq:
          type: integer
          format: int64
          description: The store change the index reflects.
          minimum: 0
        matches:
          type: array
          items:
            $ref: '#/components/schemas/MatchItem'
          description: CPs that hold, best first, at most `limit`.
        near_misses:
          type:
          - array
          - 'null'
          items:
            $ref: '#/components/schemas/NearMiss'
          description: 'With `explain`: CPs of which some condition held but not all.'
        scope:
          $ref: '#/components/schemas/Scope'
        stop_reason:
          oneOf:
          - $ref: '#/components/schemas/StopReason'
            description: 'With `decision: stop`: why.'
          - type: 'null'
        total:
          type: integer
          description: How many CPs hold (before `limit`).
          minimum: 0
        unknown:
          type: array
          items:
            $ref: '#/components/schemas/UnknownTerm'
          description: 'Fact terms that no active CP uses: they can never match.'
    TrainingRun:
      type: object
      required:
      - id
      - status
      - trigger
      - requested_by
      - overrides
      - progress
      - created_at
      - timings
      - selected_cps
      properties:
        change_seq:
          type:
          - integer
          - 'null'
          format: int64
          description: The store's change counter when the run read its CPs (`min_new_cps` counts from it).
          minimum: 0
        cps:
          type:
          - integer
          - 'null'
          format: int32
          description: How many active CPs it trained on.
          minimum: 0
        created_at:
          type: string
          format: date-time
        finished_at:
          type:
          - string
          - 'null'
          format: date-time
        id:
          type: string
          format: uuid
        overrides:
          $ref: '#/components/schemas/RunOverrides'
        progress:
          $ref: '#/components/schemas/RunProgress'
        reason:
          type:
          - string
          - 'null'
          description: Why a run failed or was cancelled (`interrupted` after a crash or restart).
        replica:
          type:
          - string
          - 'null'
          description: 'The replica that executes (or executed) it: the `replica_id` of that cpmem process.'
        requested_by:
          type: string
        result:
          type:
          - object
          - 'null'
          description: |-
            When succeeded: the same document as `cpmem train --json` (clusters, per-seed picks,
            `selected`, ...).
        review:
          oneOf:
          - $ref: '#/components/schemas/Review'
          - type: 'null'
        selected_cps:
          type: array
          items:
            type: string
            format: uuid
          description: The CP(s) it selected.
        started_at:
          type:
          - string
          - 'null'
          format: date-time
        status:
          $ref: '#/components/schemas/RunStatus'
        timings:
          type: object
          description: |-
            Phase timings in seconds: `total_seconds`; when succeeded `prepare_seconds` (the
            graphs and their sentence vectors) and `train_seconds_per_training`; and
            `encoder_load_seconds` only if the run itself loaded the encoder (the service loads
            the configured one at start unless `training.preload_encoder` is false).
        trigger:
          $ref: '#/components/schemas/Trigger'
    Trigger:
      type: string
      description: Who asked for the run.
      enum:
      - manual
      - schedule
      - cli
    UcbScore:
      type: object
      required:
      - cp
      - n
      - mean
      properties:
        cp:
          type: string
          format: uuid
        mean:
          type: number
          format: double
        n:
          type: integer
          format: int64
          description: Rewards reported for this CP in this state.
          minimum: 0
        ucb:
          type:
          - number
          - 'null'
          format: double
          description: |-
            `mean + √2·√(ln N / n)` with N the rewards of all candidates in this state;
            `null` for an untried CP, which goes first.
    UnknownTerm:
      type: object
      description: A fact term no active CP uses, as compared (case folded, `<>` removed).
      required:
      - key
      - value
      properties:
        key:
          $ref: '#/components/schemas/Key'
        value:
          type: string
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
- name: robot
  description: Episodes, tick match, rewards, outcomes, preload pins
- name: study
  description: Per-round comparison of study conditions
- name: health
  description: Liveness, readiness, metrics
- name: training
  description: Training runs, activation, the active selection
