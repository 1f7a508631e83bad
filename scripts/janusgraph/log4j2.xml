<?xml version="1.0" encoding="UTF-8"?>
<!-- Logging of the development JanusGraph server: stdout, which janusgraph.sh sends to its log. -->
<Configuration status="warn">
  <Appenders>
    <Console name="STDOUT" target="SYSTEM_OUT">
      <PatternLayout pattern="%d{HH:mm:ss.SSS} %-5level %c{1} - %msg%n"/>
    </Console>
  </Appenders>
  <Loggers>
    <Logger name="com.jcabi" level="warn"/>
    <Root level="info">
      <AppenderRef ref="STDOUT"/>
    </Root>
  </Loggers>
</Configuration>
