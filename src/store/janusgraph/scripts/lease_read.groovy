// The lease on d.name, if stored.
v = g.V().has('lease', 'lease_name', d.name).has('ns', ns).tryNext().orElse(null)
answer(v == null ? null : [holder: v.value('holder'), until_us: v.value('until_us')])
