// One live key by its hash (d.hash), or every key of the namespace.
KEY_KEYS = ['key_id', 'name', 'role', 'prefix', 'created_us', 'revoked_us'] as String[]
keyOut = { v ->
  def m = [:]
  v.properties(KEY_KEYS).each { m[it.key()] = it.value() }
  m
}
t = g.V().has('api_key', 'ns', ns)
if (d.hash != null) { t = t.has('secret_hash', d.hash).hasNot('revoked_us') }
answer(t.order().by('created_us').by('key_id').toList().collect { keyOut(it) })
