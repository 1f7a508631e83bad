<?xml version="1.0" encoding="UTF-8"?>
<!-- Logging of a development Cassandra node: stdout, which cluster.sh sends to the node's log.
     Without a configuration logback logs everything at DEBUG. -->
<configuration>
  <appender name="STDOUT" class="ch.qos.logback.core.ConsoleAppender">
    <encoder>
      <pattern>%d{HH:mm:ss.SSS} %-5level [%thread] %logger{1} - %msg%n</pattern>
    </encoder>
  </appender>
  <root level="INFO">
    <appender-ref ref="STDOUT"/>
  </root>
</configuration>
