// Gives lease d.name to d.holder until d.until_us when it is free, ran out by d.now_us, or is
// d.holder's already. The keys are locked (migration 0005): a concurrent taker fails at commit.
v = g.V().has('lease', 'lease_name', d.name).has('ns', ns).tryNext().orElse(null)
if (v == null) {
  graph.addVertex(T.label, 'lease', 'ns', ns, 'lease_name', d.name, 'holder', d.holder,
                  'until_us', d.until_us as long)
  return answer([held: true])
}
if (v.value('holder') != d.holder && (v.value('until_us') as long) > (d.now_us as long)) {
  return answer([held: false])
}
v.property('holder', d.holder)
v.property('until_us', d.until_us as long)
answer([held: true])
