KEY_KEYS = ['key_id', 'name', 'role', 'prefix', 'created_us', 'revoked_us'] as String[]
v = byId('api_key', 'key_id', d.id)
if (v == null || v.property('revoked_us').isPresent()) { return answer([error: 'not_found']) }
// In the same transaction as the revocation, so two revocations cannot both pass the count.
if (v.value('role') == 'admin' &&
    g.V().has('api_key', 'ns', ns).has('role', 'admin').hasNot('revoked_us').count().next() <= 1) {
  return answer([error: 'last_admin'])
}
v.property('revoked_us', d.revoked_us as long)
d.audit.detail = answer([name: v.value('name')])
audit(d.audit)
m = [:]
v.properties(KEY_KEYS).each { m[it.key()] = it.value() }
answer(m)
